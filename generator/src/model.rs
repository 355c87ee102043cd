//! Inference: any ONNX model that meets the design's contract (input `[batch, 100]`
//! float32 noise uniform in [-1, 1], output `[batch, 56]` radians), run with tract.
//!
//! The model is optimised once at load. Requests are batched: one tract run per request
//! (models with a fixed batch size run in chunks of it). Noise comes from a ChaCha8
//! stream seeded by the request's seed, unit after unit, so the same seed always gives
//! the same units and a request for fewer units gives a prefix of a longer one.
//!
//! Allocation: the noise lives in input tensors made at load, one for each power-of-two
//! row count up to the largest request (a request runs on the smallest that holds it, the
//! spare rows are not read), and is written in place; results are copied straight into
//! the caller's units. What still allocates per run is inside tract: its plan state
//! allocates each (optimised) node's output tensor and a few small `TVec`s every run;
//! tract 0.23 has no API to hand it output buffers.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::DimLike;
use tract_onnx::tract_hir::infer::Factoid;

use gesticulate_runtime::{Unit, MAX_UNITS_PER_REQUEST, PEPPER_JOINTS, UNIT_VALUES};

pub use gesticulate_onnx::OnnxFileError;

use crate::train::{fill_noise, NOISE_DIM};

/// Environment variable naming the model every command loads by default.
pub const MODEL_ENV: &str = "GESTICULATE_MODEL";

/// The shipped model, `generator/models/default.onnx` of the source tree this binary was
/// built from (so it is found from any working directory), unless [`MODEL_ENV`] names
/// another.
pub fn default_model_path() -> PathBuf {
    match std::env::var_os(MODEL_ENV) {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default.onnx"),
    }
}

/// Why a model could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file is missing, unreadable, not ONNX, or tract cannot prepare it. Shown in
    /// the message, so not also a `source` (which `{:#}` would print a second time).
    #[error("model {0}")]
    File(gesticulate_onnx::OnnxFileError),
    #[error(
        "model {path}: wrong input: {found}; the contract is one float32 input [batch, {NOISE_DIM}]"
    )]
    WrongInput { path: PathBuf, found: String },
    #[error(
        "model {path}: wrong output: {found}; the contract is one float32 output [batch, {UNIT_VALUES}]"
    )]
    WrongOutput { path: PathBuf, found: String },
    #[error("model {path}: run failed: {reason}")]
    Run { path: PathBuf, reason: String },
    /// The model computed a value that is not finite: no such unit is ever served.
    #[error("model {path}: unit {unit} of seed {seed} holds {value}, not a finite joint value (is a weight or its scale NaN or infinite?)")]
    NotFinite {
        path: PathBuf,
        seed: u64,
        unit: usize,
        value: f32,
    },
}

impl From<gesticulate_onnx::OnnxFileError> for ModelError {
    fn from(e: gesticulate_onnx::OnnxFileError) -> Self {
        ModelError::File(e)
    }
}

/// Units the model computes at load, to refuse one whose outputs are not finite before
/// it serves anything.
const PROBE_UNITS: usize = 16;

/// A loaded, optimised generator.
pub struct Generator {
    path: PathBuf,
    state: TypedSimpleState,
    /// Rows per run when the model fixes its batch size.
    fixed_batch: Option<usize>,
    /// Input tensors `[rows, 100]`, rows 1, 2, 4, ... (or the fixed batch alone).
    inputs: Vec<(usize, Arc<Tensor>)>,
}

impl Generator {
    /// Loads and optimises the model at `path`, checking it meets the contract and that
    /// a probe batch of its units is finite. A panic inside tract is an error naming the
    /// file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        let path = path.as_ref().to_path_buf();
        let mut generator = gesticulate_onnx::catching_panics(&path, "preparing it", || {
            Self::prepare(path.clone())
        })?;
        generator.generate(PROBE_UNITS, 0)?;
        Ok(generator)
    }

    fn prepare(path: PathBuf) -> Result<Self, ModelError> {
        let prepare = |e| ModelError::File(gesticulate_onnx::OnnxFileError::prepare(&path, e));
        let mut model = gesticulate_onnx::read_model(&path)?;
        let wrong_input = |found: String| ModelError::WrongInput {
            path: path.clone(),
            found,
        };
        if model.inputs.len() != 1 {
            return Err(wrong_input(format!("{} inputs", model.inputs.len())));
        }
        if model.outputs.len() != 1 {
            return Err(ModelError::WrongOutput {
                path: path.clone(),
                found: format!("{} outputs", model.outputs.len()),
            });
        }
        // Keep a fixed batch size the model declares; otherwise make the batch symbolic.
        let declared = model.input_fact(0).map_err(prepare)?.clone();
        let declared_dims = declared.shape.concretize();
        let fixed_batch = declared_dims
            .as_ref()
            .filter(|d| d.len() == 2)
            .and_then(|d| d[0].to_usize().ok())
            .filter(|&b| b > 0);
        if let Some(dims) = &declared_dims {
            let width = dims.get(1).and_then(|d| d.to_usize().ok());
            if dims.len() != 2 || width.is_some_and(|w| w != NOISE_DIM) {
                let dims: Vec<String> = dims.iter().map(|d| d.to_string()).collect();
                return Err(wrong_input(format!("[{}]", dims.join(", "))));
            }
        }
        if let Some(dt) = declared.datum_type.concretize() {
            if dt != f32::datum_type() {
                return Err(wrong_input(format!("{dt:?}")));
            }
        }
        let batch_dim = match fixed_batch {
            Some(b) => b.to_dim(),
            None => model.symbols.sym("batch").to_dim(),
        };
        model
            .set_input_fact(0, f32::fact([batch_dim, NOISE_DIM.to_dim()]).into())
            .map_err(prepare)?;
        let typed = model.into_typed().map_err(prepare)?;
        let output = typed.output_fact(0).map_err(prepare)?;
        let out_ok = output.datum_type == f32::datum_type()
            && output.rank() == 2
            && output.shape[1].to_usize().ok() == Some(UNIT_VALUES);
        if !out_ok {
            return Err(ModelError::WrongOutput {
                path: path.clone(),
                found: gesticulate_onnx::describe_fact(output),
            });
        }
        let runnable = typed
            .into_optimized()
            .and_then(|m| m.into_runnable())
            .map_err(prepare)?;
        let state = TypedSimpleState::new(&runnable).map_err(prepare)?;
        let row_counts: Vec<usize> = match fixed_batch {
            Some(b) => vec![b],
            None => std::iter::successors(Some(1usize), |r| Some(r * 2))
                .take_while(|&r| r < 2 * MAX_UNITS_PER_REQUEST)
                .collect(),
        };
        let inputs = row_counts
            .into_iter()
            .map(|rows| {
                Tensor::zero::<f32>(&[rows, NOISE_DIM])
                    .map(|t| (rows, Arc::new(t)))
                    .map_err(prepare)
            })
            .collect::<Result<_, _>>()?;
        Ok(Self {
            path,
            state,
            fixed_batch,
            inputs,
        })
    }

    /// The file the model came from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Fills `out` with units for `seed` (`out.len()` of them: the count).
    pub fn generate_into(&mut self, seed: u64, out: &mut [Unit]) -> Result<(), ModelError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let max_rows = self.inputs.last().map(|(r, _)| *r).unwrap_or(1);
        let rows = self.fixed_batch.unwrap_or(max_rows);
        for (k, chunk) in out.chunks_mut(rows).enumerate() {
            self.run_chunk(seed, k * rows, &mut rng, chunk)?;
        }
        Ok(())
    }

    /// `count` units for `seed`, as a vector (offline use; the service uses
    /// [`Generator::generate_into`]).
    pub fn generate(&mut self, count: usize, seed: u64) -> Result<Vec<Unit>, ModelError> {
        let mut out = vec![Unit::default(); count];
        self.generate_into(seed, &mut out)?;
        Ok(out)
    }

    fn run_chunk(
        &mut self,
        seed: u64,
        first_unit: usize,
        rng: &mut ChaCha8Rng,
        out: &mut [Unit],
    ) -> Result<(), ModelError> {
        let run_err = |path: &Path, e: TractError| ModelError::Run {
            path: path.to_owned(),
            reason: format!("{e:#}"),
        };
        let n = out.len();
        let slot = self
            .inputs
            .iter()
            .position(|(rows, _)| *rows >= n)
            .expect("chunks never exceed the largest input");
        let input = &mut self.inputs[slot].1;
        if Arc::get_mut(input).is_none() {
            // tract kept a reference to the last run's input: make a fresh one.
            *input = Arc::new((**input).clone());
        }
        {
            let tensor = Arc::get_mut(input).expect("just made unique");
            let mut view = tensor
                .try_as_plain_ram_mut()
                .map_err(|e| run_err(&self.path, e))?;
            let noise = view
                .as_slice_mut::<f32>()
                .map_err(|e| run_err(&self.path, e))?;
            // Only the rows asked for get noise; spare rows keep what they held.
            fill_noise(rng, &mut noise[..n * NOISE_DIM]);
        }
        let (state, path) = (&mut self.state, &self.path);
        let outputs = gesticulate_onnx::catching_panics(path, "running it", || {
            state
                .run(tvec![input.clone().into_tvalue()])
                .map_err(|e| run_err(path, e))
        })?;
        let view = outputs[0]
            .try_as_plain_ram()
            .map_err(|e| run_err(&self.path, e))?;
        let values = view.as_slice::<f32>().map_err(|e| run_err(&self.path, e))?;
        let values = &values[..(n * UNIT_VALUES).min(values.len())];
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(ModelError::NotFinite {
                path: self.path.clone(),
                seed,
                unit: first_unit + i / UNIT_VALUES,
                value: values[i],
            });
        }
        for (unit, values) in out.iter_mut().zip(values.chunks_exact(UNIT_VALUES)) {
            for (pose, values) in unit
                .poses
                .iter_mut()
                .zip(values.chunks_exact(PEPPER_JOINTS))
            {
                pose.copy_from_slice(values);
            }
        }
        Ok(())
    }
}
