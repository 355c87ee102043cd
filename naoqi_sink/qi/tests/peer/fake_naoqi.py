#!/usr/bin/env python3
"""A stand-in NAOqi served by the official libqi (PyPI `qi` 3.1.5).

Registers fake ALMotion, ALTextToSpeech, ALMemory, ALSpeakingMovement and ALAutonomousLife
services on a standalone session and records every call (service, method, args, and `t`,
the CLOCK_MONOTONIC time it arrived) to a JSON Lines file, one line a call, appended as
it comes (a line `{"update": N, ...}` adds fields to call N once it returns). The method
signatures are NAOqi's (setAngles `(mmf)`, angleInterpolation `(mmmb)`, say `(s)`), so a
client must find them through metaObject and encode its arguments as the real robot
expects.

    fake_naoqi.py --url tcp://127.0.0.1:0 --record calls.jsonl --ready ready.txt
                  [--say-seconds S | --say-wpm W] [--voice-slowdown F] [--no-bookmarks]
                  [--stop-short JOINT=LIMIT ...]

Writes the endpoint it listens on to the `--ready` file once the services are registered.
It is stateful, as a robot is, and outlives its clients: the joints follow each
`angleInterpolation` over time (piecewise linear from where they were; `getAngles` reads
them mid-motion; its record keeps the `start` pose), which returns when the motion ends or
`killTasksUsingResources`/`killAll`/a newer motion stops it; `say` blocks until
`ALTextToSpeech.stopAll` or 20 s (or `--say-seconds`, or `--say-wpm`: a voice of that
length), and `ALMemory.getData("ALTextToSpeech/TextDone")` says 0 while it speaks, as
NAOqi does; Autonomous Life's state and speaking movement's switch are kept (starting
`solitary` and enabled). `--stop-short HeadYaw=0.2` plays a NAOqi reflex (collision
protection stopping an arm): that joint never goes past 0.2 from the side it starts on,
whatever it is sent, and `getAngles` says where it stopped. Non-finite numbers are
recorded as strings ("nan", "inf").

ALMemory has NAOqi's events: `subscriber(key)` returns an object whose signal `signal`
(`(m)`) carries each new value of the key, `raiseEvent` and `insertData` set a key and
raise it. While `say` speaks, its voice raises `ALTextToSpeech/TextStarted` (1) and
`TextDone` (0, then 1 at the end; `TextInterrupted` 1 first if `stopAll` cut it short),
`CurrentBookMark` N when it reaches each `\\mrk=N\\` tag and `PositionOfCurrentWord` (the
word's character index in the text as sent) at each word. The voice's timing: the
utterance lasts its duration (`--say-seconds`, `--say-wpm` over the words spoken, else
20 s) times `--voice-slowdown` (1.3: 30 % slower), and reaches a point of the text in
proportion to the characters spoken before it (tags and spaces not counted).
`--no-bookmarks` plays a voice that reads bookmarks but never reports them. Every
event of a key that `subscriber` was asked for is recorded as a line `{"service": "ALMemory", "method": "event", "args": [key,
value], "t": ..., "offset": seconds after say began (planned), "subscribed": bool}`; a
subscriber's signal gaining or losing its last remote subscriber (`registerEvent`,
`unregisterEvent`) as `{"method": "subscriberSignal", "args": [key, connected]}`.
"""
import argparse
import json
import math
import os
import re
import sys
import threading
import time

import qi

LOCK = threading.Lock()
COUNT = 0
RECORD = None
ARGS = None


def to_json(value):
    if isinstance(value, (list, tuple)):
        return [to_json(v) for v in value]
    if isinstance(value, dict):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, float) and not math.isfinite(value):
        # JSON has no NaN or infinity: a string, which a reader counts as not a number.
        return str(value)
    return value


def write_line(entry):
    RECORD.write(json.dumps(entry, allow_nan=False) + "\n")
    RECORD.flush()


def record(service, method, *args, **extra):
    """Appends one call, with the time it arrived (CLOCK_MONOTONIC, as the sink's)."""
    global COUNT
    with LOCK:
        entry = {"service": service, "method": method, "args": to_json(list(args)),
                 "t": time.monotonic()}
        entry.update(to_json(extra))
        write_line(entry)
        COUNT += 1
        return COUNT - 1


def update(index, **extra):
    """Adds fields to call `index` (a line {"update": index, ...} the reader merges)."""
    with LOCK:
        entry = {"update": index}
        entry.update(to_json(extra))
        write_line(entry)


JOINTS = ["HeadYaw", "HeadPitch", "LShoulderPitch", "LShoulderRoll", "LElbowYaw",
          "LElbowRoll", "LWristYaw", "LHand", "RShoulderPitch", "RShoulderRoll",
          "RElbowYaw", "RElbowRoll", "RWristYaw", "RHand"]


# Where the joints start, as a robot just switched on.
# Arms hanging, a little out and bent: inside Pepper's joint limits and clear of its body,
# as a real robot always is (rolls of 0 are outside the limits and put the hands on the
# hips, so the first motion from there counted as a collision in the soak).
INITIAL_POSE = {name: 0.0 for name in JOINTS}
INITIAL_POSE.update({
    "LShoulderPitch": 1.5, "RShoulderPitch": 1.5,
    "LShoulderRoll": 0.1, "RShoulderRoll": -0.1,
    "LElbowRoll": -0.1, "RElbowRoll": 0.1,
    "LHand": 0.6, "RHand": 0.6,
})
# --stop-short: joint -> the limit a reflex stops it at.
REFLEXES = {}


class Interpolation:
    """An angleInterpolation in progress: piecewise linear from the pose it started from
    through its keyframes, as the robot's joints move."""

    def __init__(self, start, names, angle_lists, time_lists):
        self.t0 = time.monotonic()
        self.start = dict(start)
        self.keys = {}
        for n, a, t in zip(names, angle_lists, time_lists):
            a = a if isinstance(a, (list, tuple)) else [a]
            t = t if isinstance(t, (list, tuple)) else [t]
            self.keys[n] = list(zip(t, a))
        self.end = max((k[-1][0] for k in self.keys.values() if k), default=0.0)
        self.killed = threading.Event()

    def angles_at(self, now):
        elapsed = now - self.t0
        out = dict(self.start)
        for n, keys in self.keys.items():
            prev_t, prev_a = 0.0, self.start.get(n, 0.0)
            value = prev_a
            for t, a in keys:
                if elapsed >= t:
                    value = a
                    prev_t, prev_a = t, a
                    continue
                span = t - prev_t
                f = (elapsed - prev_t) / span if span > 0 else 1.0
                value = prev_a + (a - prev_a) * max(0.0, min(1.0, f))
                break
            out[n] = value
        return out


# Blocking methods must not hold up others (stopAll during say), as on the robot.
@qi.multiThreaded()
class ALMotion:
    def __init__(self):
        self.base = dict(INITIAL_POSE)
        self.task = None
        self.lock = threading.Lock()

    def _stopped_short(self, angles):
        """`angles` with the joints of --stop-short held at their limit (a reflex)."""
        out = dict(angles)
        for name, limit in REFLEXES.items():
            if name in out:
                starts_below = INITIAL_POSE.get(name, 0.0) <= limit
                out[name] = min(out[name], limit) if starts_below else max(out[name], limit)
        return out

    def _angles(self):
        """Where the joints are now; settles a finished or killed task into the base."""
        with self.lock:
            return self._angles_locked()

    def _angles_locked(self):
        if self.task is None:
            return dict(self.base)
        now = time.monotonic()
        angles = self._stopped_short(self.task.angles_at(now))
        if self.task.killed.is_set() or now - self.task.t0 >= self.task.end:
            self.base = angles
            self.task = None
        return angles

    def _stop_task(self):
        with self.lock:
            if self.task is not None:
                self.base = self._stopped_short(self.task.angles_at(time.monotonic()))
                self.task.killed.set()
                self.task = None

    @qi.bind(qi.Void, ())
    def wakeUp(self):
        record("ALMotion", "wakeUp")

    @qi.bind(qi.Void, (qi.Dynamic, qi.Dynamic))
    def setStiffnesses(self, names, stiffnesses):
        record("ALMotion", "setStiffnesses", names, stiffnesses)

    @qi.bind(qi.Void, (qi.Dynamic, qi.Dynamic, qi.Float))
    def setAngles(self, names, angles, fraction_max_speed):
        # A streamed pose takes over from an interpolation on the same joints.
        self._stop_task()
        # Where the robot was when the pose came: it moves from there, as a real one does.
        with self.lock:
            start = self._angles_locked()
        record("ALMotion", "setAngles", names, angles, fraction_max_speed,
               start=[start.get(n, 0.0) for n in JOINTS])
        names = [names] if isinstance(names, str) else names
        angles = [angles] if not isinstance(angles, (list, tuple)) else angles
        with self.lock:
            for n, a in zip(names, angles):
                self.base[n] = a
            self.base = self._stopped_short(self.base)

    @qi.bind(qi.List(qi.Float), (qi.Dynamic, qi.Bool))
    def getAngles(self, names, use_sensors):
        record("ALMotion", "getAngles", names, use_sensors)
        names = [names] if isinstance(names, str) else names
        angles = self._angles()
        return [angles.get(n, 0.0) for n in names]

    @qi.bind(qi.Void, (qi.Dynamic, qi.Dynamic, qi.Dynamic, qi.Bool))
    def angleInterpolation(self, names, angle_lists, time_lists, is_absolute):
        # A new interpolation on the same joints replaces the one running, as on the robot.
        with self.lock:
            start = self._angles_locked()
            if self.task is not None:
                self.task.killed.set()
            task = Interpolation(start, names, angle_lists, time_lists)
            self.task = task
        index = record("ALMotion", "angleInterpolation", names, angle_lists, time_lists,
                       is_absolute, start=[start.get(n, 0.0) for n in JOINTS])
        # Returns when the motion ends or is killed; 20 s at most.
        stopped = task.killed.wait(min(task.end, 20.0))
        update(index, timed_out=False, stopped=stopped, t_end=time.monotonic())
        self._angles()

    @qi.bind(qi.Void, (qi.Dynamic,))
    def killTasksUsingResources(self, names):
        record("ALMotion", "killTasksUsingResources", names)
        self._stop_task()

    @qi.bind(qi.Void, ())
    def killAll(self):
        record("ALMotion", "killAll")
        self._stop_task()

    @qi.bind(qi.Void, (qi.String,))
    def fail(self, why):
        raise RuntimeError("ALMotion refused: " + why)


# A NAOqi tag in a text (`\\mrk=2\\`, `\\pau=500\\`, `\\rspd=80\\`): read, never spoken.
TAG = re.compile(r"\\([A-Za-z]+)=([^\\]*)\\")


def voice_timeline(text, duration):
    """The events a voice raises saying `text` over `duration` seconds, as (offset, key,
    value): it reaches a point in proportion to the characters spoken before it (tags and
    whitespace not counted)."""
    spoken_before = []  # (index in text, characters spoken before it)
    marks = []  # (index in text, bookmark number)
    words = []  # index in text of each word's first character
    count = 0
    at = 0
    in_word = False
    while at < len(text):
        tag = TAG.match(text, at)
        if tag:
            if tag.group(1).lower() == "mrk":
                try:
                    marks.append((count, int(tag.group(2))))
                except ValueError:
                    pass
            at = tag.end()
            in_word = False
            continue
        if text[at].isspace():
            in_word = False
        else:
            if not in_word:
                words.append((count, at))
            in_word = True
            count += 1
        at += 1
    total = max(count, 1)
    events = [(0.0, "ALTextToSpeech/TextStarted", 1)]
    if not ARGS.no_bookmarks:
        events += [(duration * c / total, "ALTextToSpeech/CurrentBookMark", n)
                   for c, n in marks]
    events += [(duration * c / total, "ALTextToSpeech/PositionOfCurrentWord", i)
               for c, i in words]
    # Stable: at one instant a bookmark comes before the word it stands in front of.
    events.sort(key=lambda e: e[0])
    return events


def spoken_words(text):
    return len(TAG.sub(" ", text).split())


# Blocking methods must not hold up others (stopAll during say), as on the robot.
@qi.multiThreaded()
class ALTextToSpeech:
    def __init__(self):
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.speaking = 0
        self.memory = None

    @qi.bind(qi.Void, (qi.String,))
    def say(self, text):
        self.stop.clear()
        index = record("ALTextToSpeech", "say", text)
        t0 = time.monotonic()
        with self.lock:
            self.speaking += 1
        try:
            seconds = ARGS.say_seconds
            if ARGS.say_wpm is not None:
                seconds = spoken_words(text) * 60.0 / ARGS.say_wpm
            timed = seconds is not None
            duration = (seconds if timed else 20.0) * ARGS.voice_slowdown
            self.memory.emit("ALTextToSpeech/TextDone", 0, offset=0.0)
            stopped = False
            for offset, key, value in voice_timeline(text, duration):
                stopped = self.stop.wait(max(0.0, t0 + offset - time.monotonic()))
                if stopped:
                    break
                self.memory.emit(key, value, offset=offset)
            if not stopped:
                stopped = self.stop.wait(max(0.0, t0 + duration - time.monotonic()))
            end = time.monotonic() - t0
            if stopped:
                self.memory.emit("ALTextToSpeech/TextInterrupted", 1, offset=end)
            self.memory.emit("ALTextToSpeech/TextDone", 1, offset=end)
            if timed:
                update(index, stopped=stopped, t_end=time.monotonic())
            else:
                update(index, timed_out=not stopped, t_end=time.monotonic())
        finally:
            with self.lock:
                self.speaking -= 1

    @qi.bind(qi.Void, ())
    def stopAll(self):
        record("ALTextToSpeech", "stopAll")
        self.stop.set()


class MemorySubscriber:
    """What `ALMemory.subscriber(key)` returns: an object with the signal `signal`, raised
    with each new value of the key."""

    def __init__(self, key):
        self.key = key
        # onConnect: libqi calls it when the signal gains its first subscriber
        # (registerEvent) and loses its last (unregisterEvent, or the client gone).
        self.signal = qi.Signal("(m)", self._connected)
        self.connected = False

    def _connected(self, connected):
        self.connected = connected
        record("ALMemory", "subscriberSignal", self.key, connected)


class ALMemory:
    """Keys set by `insertData` / `raiseEvent` (or by the voice), and NAOqi's
    `ALTextToSpeech/TextDone`: 1 when no text is being said, 0 while one is."""

    def __init__(self, tts):
        self.tts = tts
        self.data = {}
        self.subscribers = {}
        self.lock = threading.Lock()

    def emit(self, key, value, **extra):
        """Sets `key` and raises it to its subscriber's signal; recorded with its time."""
        with self.lock:
            self.data[key] = value
            subscriber = self.subscribers.get(key)
        # Only keys someone asked a subscriber of are recorded: the record of a client
        # that never subscribes stays its calls alone.
        if subscriber is not None:
            record("ALMemory", "event", key, value, subscribed=subscriber.connected, **extra)
            subscriber.signal(value)

    @qi.bind(qi.Dynamic, (qi.String,))
    def getData(self, key):
        record("ALMemory", "getData", key)
        if key == "ALTextToSpeech/TextDone":
            return 0 if self.tts.speaking > 0 else 1
        with self.lock:
            if key in self.data:
                return self.data[key]
        raise RuntimeError("ALMemory: no data for key " + key)

    @qi.bind(qi.Object, (qi.String,))
    def subscriber(self, key):
        record("ALMemory", "subscriber", key)
        with self.lock:
            if key not in self.subscribers:
                self.subscribers[key] = MemorySubscriber(key)
            return self.subscribers[key]

    @qi.bind(qi.Void, (qi.String, qi.Dynamic))
    def raiseEvent(self, key, value):
        record("ALMemory", "raiseEvent", key, value)
        self.emit(key, value)

    @qi.bind(qi.Void, (qi.String, qi.Dynamic))
    def insertData(self, key, value):
        record("ALMemory", "insertData", key, value)
        self.emit(key, value)


class ALSpeakingMovement:
    def __init__(self):
        self.enabled = True

    @qi.bind(qi.Bool, ())
    def isEnabled(self):
        record("ALSpeakingMovement", "isEnabled")
        return self.enabled

    @qi.bind(qi.Void, (qi.Bool,))
    def setEnabled(self, enabled):
        record("ALSpeakingMovement", "setEnabled", enabled)
        self.enabled = enabled


class ALAutonomousLife:
    def __init__(self):
        self.state = "solitary"

    @qi.bind(qi.String, ())
    def getState(self):
        record("ALAutonomousLife", "getState")
        return self.state

    @qi.bind(qi.Void, (qi.String,))
    def setState(self, state):
        record("ALAutonomousLife", "setState", state)
        self.state = state


def main():
    global ARGS, RECORD
    parser = argparse.ArgumentParser()
    parser.add_argument("--url", default="tcp://127.0.0.1:0")
    parser.add_argument("--record", required=True)
    parser.add_argument("--ready", required=True)
    parser.add_argument("--say-seconds", type=float, default=None,
                        help="say returns after this long, as a voice would")
    parser.add_argument("--say-wpm", type=float, default=None,
                        help="say lasts as long as a voice of this many words a minute")
    parser.add_argument("--voice-slowdown", type=float, default=1.0, metavar="F",
                        help="the voice takes F times its duration (1.3: 30 %% slower)")
    parser.add_argument("--no-bookmarks", action="store_true",
                        help="the voice never raises ALTextToSpeech/CurrentBookMark")
    parser.add_argument("--stop-short", action="append", default=[], metavar="JOINT=LIMIT",
                        help="the joint stops at LIMIT whatever it is sent, as a reflex")
    ARGS = parser.parse_args()
    for spec in ARGS.stop_short:
        name, _, limit = spec.partition("=")
        if name not in JOINTS:
            parser.error("--stop-short %s: no joint %r" % (spec, name))
        REFLEXES[name] = float(limit)
    RECORD = open(ARGS.record, "w", buffering=1)
    app = qi.Application(["fake_naoqi"])
    session = qi.Session()
    session.listenStandalone(ARGS.url)
    tts = ALTextToSpeech()
    tts.memory = ALMemory(tts)
    services = [("ALMotion", ALMotion()), ("ALTextToSpeech", tts), ("ALMemory", tts.memory),
                ("ALSpeakingMovement", ALSpeakingMovement()),
                ("ALAutonomousLife", ALAutonomousLife())]
    for name, obj in services:
        session.registerService(name, obj)
    endpoints = [str(e) for e in session.endpoints()]
    with open(ARGS.ready + ".tmp", "w") as f:
        f.write(endpoints[0] + "\n")
    os.replace(ARGS.ready + ".tmp", ARGS.ready)
    print("fake_naoqi listening on", endpoints, flush=True)
    # Run until the test kills us or closes stdin.
    try:
        sys.stdin.read()
    except Exception:
        pass


if __name__ == "__main__":
    main()
