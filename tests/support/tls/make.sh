#!/usr/bin/env bash
# Test-only certificates for the bridge's TLS tests (tests/bridge_tls.rs): a CA, a server
# certificate it signs for 127.0.0.1, and a second CA nobody trusts. Valid 100 years;
# the keys are public test data, never use them for anything else.
set -euo pipefail
cd "$(dirname "$0")"
days=36500
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days $days \
    -subj "/CN=gesticulate test CA" -keyout ca-key.pem -out ca.pem \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign"
openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes \
    -subj "/CN=127.0.0.1" -keyout server-key.pem -out server.csr
printf 'basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=IP:127.0.0.1\n' > server.ext
openssl x509 -req -in server.csr -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days $days \
    -extfile server.ext -out server.pem
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days $days \
    -subj "/CN=gesticulate untrusted CA" -keyout other-ca-key.pem -out other-ca.pem \
    -addext "basicConstraints=critical,CA:TRUE"
rm -f server.csr server.ext ca.srl ca-key.pem other-ca-key.pem
