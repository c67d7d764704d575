"""Bad inputs, table-driven: every file and flag a user can get wrong ends with exit status 2,
one line ``ballcatch: error: ...`` that names the file, field or flag, no traceback, and
nothing written (issue 16, item 1).

Each row is (id, argv, files, expected): ``files`` maps names to contents (str, bytes, or
`DIR` for a directory) written to ``tmp_path`` first; ``{tmp}`` in argv is ``tmp_path``;
``expected`` is a piece of the error line. Every error is raised before any simulation, table
or video work, so a row costs milliseconds.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ballcatch.cli import main

DIR = object()  # a directory in ``files``

GOOD_THROW = {"position": [0.5, 2.45, 1.4], "velocity": [0.0, -3.5, 2.719]}
GOOD_DISTRIBUTION = {
    "name": "mine",
    "kind": "aimed",
    "aim_low": [0.4, -0.2, 0.7],
    "aim_high": [0.6, 0.4, 1.2],
    "flight_time": [0.6, 0.9],
    "release_low": [0.35, 2.3, 1.2],
    "release_high": [0.65, 2.6, 1.6],
}
TSV = "NO_OF_FRAMES\t2\nFREQUENCY\t{f}\nFrame\tTime\t X\t Y\t Z\n1\t0\t1\t2\t3\n2\t0.01\t1\t2\t3\n"
BINARY = bytes(range(256)) * 8
HUGE_INT_THROW = '{"position": [0.5, 2, 1' + "0" * 5000 + '], "velocity": [0, -3, 2]}'


def _throw(**changes) -> str:
    return json.dumps({**GOOD_THROW, **changes})


def _dist(**changes) -> str:
    return json.dumps({**GOOD_DISTRIBUTION, **changes})


def _toml(text: str) -> dict:
    return {"c.toml": text}


def _config_rows():
    """``coverage --config c.toml`` (the cheapest command) with a bad scenario file."""
    cases = [
        ("config-binary", {"c.toml": BINARY}, "c.toml: not a UTF-8 text file"),
        ("config-directory", {"c.toml": DIR}, "c.toml: Is a directory"),
        ("config-bracket-x200000", _toml("[" * 200_000), "c.toml: invalid TOML"),
        ("config-nested-arrays", _toml("a = " + "[" * 200_000), "c.toml: invalid TOML"),
        ("config-unicode-garbage", _toml("ß∂ƒ = ☃\n"), "c.toml: invalid TOML"),
        ("config-nul-bytes", {"c.toml": b"[ball]\x00radius = 1\n"}, "c.toml: invalid TOML"),
        ("config-width-int64", _toml("[cameras]\nwidth = 9223372036854775807\n"),
         "c.toml: cameras.width: must be <= 16384"),
        ("config-width-zero", _toml("[cameras]\nwidth = 0\n"), "cameras.width: must be > 0"),
        ("config-height-string", _toml('[cameras]\nheight = "big"\n'),
         "cameras.height: expected an integer"),
        ("config-camera-rate-zero", _toml("[cameras]\nrate_hz = 0\n"), "cameras.rate_hz"),
        ("config-camera-far", _toml("[cameras]\nheight_z = 1e9\n"), "cameras.height_z"),
        ("config-fixation-short", _toml("[cameras]\nfixation_point = [1, 2]\n"),
         "cameras.fixation_point: expected 3 numbers"),
        ("config-gravity-1e12", _toml("[world]\ngravity = 1e12\n"),
         "world.gravity: must be <= 50"),
        ("config-gravity-nan", _toml("[world]\ngravity = nan\n"), "world.gravity: must be finite"),
        ("config-timestep-tiny", _toml("[world]\ntimestep = 1e-12\n"), "world.timestep"),
        ("config-ball-3m", _toml("[ball]\nradius = 3.0\n"), "ball.radius: must be <= 0.5"),
        ("config-ball-inf", _toml("[ball]\nradius = inf\n"), "ball.radius: must be finite"),
        ("config-ball-mass-negative", _toml("[ball]\nmass = -1\n"), "ball.mass: must be > 0"),
        ("config-ball-mass-huge", _toml("[ball]\nmass = 1e6\n"), "ball.mass: must be <= 20"),
        ("config-ball-bool", _toml("[ball]\nradius = true\n"), "ball.radius: expected a number"),
        ("config-unknown-section", _toml("[wheels]\nn = 4\n"), "wheels: unknown section"),
        ("config-unknown-key", _toml('[ball]\ncolour = "orange"\n'), "ball.colour: unknown key"),
        ("config-section-not-table", _toml("ball = 3\n"), "ball: expected a table"),
        ("config-seed-negative", _toml("seed = -1\n"), "seed: must be in"),
        ("config-duration-huge", _toml("[catching]\nduration = 1e9\n"), "catching.duration"),
        ("config-candidates-huge", _toml("[planning]\ncandidates = 1000000000\n"),
         "planning.candidates: must be <= 1000"),
        ("config-missing-file", {}, "c.toml: No such file or directory"),
        ("config-empty-string-key", _toml('[robot]\nname = ""\n'),
         "robot.name: must not be empty"),
        ("config-robot-path", _toml('[robot]\nname = "../../etc"\n'), "robot.name: must be"),
        ("config-seed-float", _toml("seed = 1.5\n"), "seed: expected an integer"),
        ("config-hollow-int", _toml("[ball]\nhollow = 1\n"), "ball.hollow: expected true or false"),
        ("config-blob-areas-crossed",
         _toml("[perception]\nmin_blob_area = 5000\nmax_blob_area = 100\n"),
         "perception.min_blob_area: must be <= perception.max_blob_area"),
        ("config-fill-crossed", _toml("[perception]\nmin_fill_ratio = 0.9\nmax_fill_ratio = 0.5\n"),
         "perception.min_fill_ratio"),
        ("config-hsv-crossed",
         _toml("[perception]\nhsv_low = [20, 120, 50]\nhsv_high = [10, 255, 255]\n"),
         "perception.hsv_low[0]: must be <= hsv_high[0]"),
        ("config-hsv-256", _toml("[perception]\nhsv_high = [16, 256, 255]\n"),
         "perception.hsv_high"),
        ("config-port-huge", _toml("[perception]\nlink_port = 70000\n"), "perception.link_port"),
        ("config-grid-huge", _toml("[catch_region]\nx = [0.25, 0.85, 0.001]\n"),
         "catch_region: the table would hold"),
        ("config-list-huge", _toml("[planning.moving]\nexit_up = [" + "1.0, " * 200 + "]\n"),
         "planning.moving.exit_up: must hold at most 100"),
        ("config-int-beyond-float", _toml("[ball]\nradius = 1" + "0" * 400 + "\n"),
         "ball.radius: must be finite"),
        ("config-int-5000-digits", _toml("seed = 1" + "0" * 5000 + "\n"), "c.toml: invalid TOML"),
        ("config-rate-not-dividing", _toml("[controller]\nrate_hz = 333\n"), "controller.rate_hz"),
    ]  # fmt: skip
    for name, files, expected in cases:
        yield name, ["coverage", "--config", "{tmp}/c.toml"], files, expected


def _throw_rows():
    """``catch --throw t.json`` with a bad throw file."""
    cases = [
        ("throw-1e6-m-per-s", _throw(velocity=[1e6, 0, 0]), "t.json.velocity: speed must be"),
        ("throw-in-floor", _throw(position=[0.5, 1.0, 0.05]), "t.json.position: the ball"),
        ("throw-below-floor", _throw(position=[0.5, 1.0, -1.0]), "t.json.position: z must be"),
        ("throw-inside-robot", _throw(position=[0.0, 0.0, 0.3]), "inside the robot"),
        ("throw-inside-plate", _throw(position=[0.5, 0.2, 0.95]), "inside the robot"),
        ("throw-inside-camera", _throw(position=[-0.5, 3.5, 1.5]), "inside camera 1"),
        ("throw-far-away", _throw(position=[1e9, 0, 1]), "t.json.position: must lie within"),
        ("throw-nan", '{"position": [0.5, 2, NaN], "velocity": [0, -3, 2]}',
         "t.json.position: expected three finite numbers"),
        ("throw-infinity", '{"position": [0.5, 2, 1], "velocity": [0, -Infinity, 2]}',
         "t.json.velocity: expected three finite numbers"),
        ("throw-strings", _throw(velocity=["0", "-3", "2"]), "t.json.velocity: expected three"),
        ("throw-two-numbers", _throw(position=[0.5, 2]), "t.json.position: expected three"),
        ("throw-extra-key", _throw(spin=3), "t.json: unknown field 'spin'"),
        ("throw-missing-velocity", json.dumps({"position": [0.5, 2, 1]}),
         "t.json.velocity: missing"),
        ("throw-not-an-object", "[1, 2, 3]", "t.json: expected a JSON object"),
        ("throw-empty-file", "", "t.json: not valid JSON"),
        ("throw-binary", BINARY, "t.json: not a UTF-8 text file"),
        ("throw-nested", "[" * 200_000, "t.json: not valid JSON"),
        ("throw-int-beyond-float", _throw(position=[0.5, 2, 10**400]),
         "t.json.position: expected three finite numbers"),
        ("throw-int-5000-digits", HUGE_INT_THROW, "t.json: not valid JSON"),
        ("throw-ball-3m", _throw(ball={"radius": 3.0}), "t.json.ball.radius: must be <= 0.5"),
        ("throw-ball-unknown", _throw(ball={"colour": 1}), "t.json.ball.colour: unknown key"),
        ("throw-ball-not-object", _throw(ball=[1]), "t.json.ball: expected an object"),
        ("throw-spin-nan", '{"position": [0.5, 2, 1], "velocity": [0, -3, 2], '
         '"angular_velocity": [NaN, 0, 0]}', "t.json.angular_velocity: expected three finite"),
        ("throw-spin-two-numbers", _throw(angular_velocity=[1.0, 2.0]),
         "t.json.angular_velocity: expected three"),
        ("throw-spin-300-rad-s", _throw(angular_velocity=[300.0, 0.0, 0.0]),
         "t.json.angular_velocity: |angular velocity| must be <= 200"),
    ]  # fmt: skip
    for name, content, expected in cases:
        files = {"t.json": content}
        yield name, ["catch", "--throw", "{tmp}/t.json", "--out", "{tmp}/out"], files, expected
    yield ("throw-directory", ["catch", "--throw", "{tmp}/t.json", "--out", "{tmp}/out"],
           {"t.json": DIR}, "t.json: Is a directory")  # fmt: skip
    yield ("throw-missing", ["catch", "--throw", "{tmp}/t.json", "--out", "{tmp}/out"], {},
           "t.json: No such file or directory")  # fmt: skip


def _distribution_rows():
    """``throws --distribution d.json`` with a bad distribution file."""
    cases = [
        ("dist-missing-kind", json.dumps({"name": "x"}), "d.json: kind: missing"),
        ("dist-bad-kind", _dist(kind="lob"), "d.json: kind"),
        ("dist-gravity-1e12", _dist(gravity=1e12), "d.json: gravity: must be <= 50"),
        ("dist-speed-1e6", _dist(kind="arrival", speed=[1, 1e6], descent_deg=[10, 20]),
         "d.json: speed[1]: must be <= 50"),
        ("dist-unknown-field", _dist(sped=3), "d.json: unknown field 'sped'"),
        ("dist-flight-reversed", _dist(flight_time=[1.0, 0.5]), "d.json: flight_time"),
        ("dist-flight-zero", _dist(flight_time=[0, 0.5]), "d.json: flight_time[0]: must be > 0"),
        ("dist-arrival-needs-speed", _dist(kind="arrival"), "d.json: speed: needed"),
        ("dist-string-number", _dist(aim_low=[0.4, "a", 0.7]), "d.json: aim_low[1]"),
        ("dist-bool-number", _dist(heading_deg=True), "d.json: heading_deg"),
        ("dist-nan", _dist(gravity=float("nan")), "d.json: gravity: must be finite"),
        ("dist-not-an-object", "[]", "d.json: expected a JSON object"),
        ("dist-binary", BINARY, "d.json: not a UTF-8 text file"),
        ("dist-empty", "", "d.json: not valid JSON"),
        ("dist-spin-40-rps", _dist(spin_rps=[1.0, 40.0]), "d.json: spin_rps[1]: must be <= 30"),
        ("dist-spin-reversed", _dist(spin_rps=[3.0, 1.0]), "d.json: spin_rps: expected low"),
        ("dist-spin-tilt-200", _dist(spin_rps=[1.0, 2.0], spin_tilt_deg=200.0),
         "d.json: spin_tilt_deg: must be <= 180"),
        ("dist-release-in-floor",
         _dist(release_low=[0.35, 2.3, -1.0], release_high=[0.65, 2.6, -0.5]),
         "--distribution {tmp}/d.json:1.position: z must be above the floor"),
    ]  # fmt: skip
    for name, content, expected in cases:
        argv = ["throws", "--distribution", "{tmp}/d.json", "--n", "3", "--out", "{tmp}/t.jsonl"]
        yield name, argv, {"d.json": content}, expected
    argv = ["throws", "--distribution", "nonsense", "--n", "3", "--out", "{tmp}/t.jsonl"]
    yield "dist-unknown-name", argv, {}, "--distribution: 'nonsense' is neither a known one"


def _flag_rows():
    """Flags out of range or of the wrong kind, and output paths that cannot be written."""
    tmp_out = ["--out", "{tmp}/out"]
    jsonl = ["--out", "{tmp}/t.jsonl"]
    afile = {"afile": "x"}
    rows = [
        ("throws-n-negative", ["throws", "--n", "-3", *jsonl], {}, "argument --n"),
        ("throws-n-zero", ["throws", "--n", "0", *jsonl], {}, "argument --n"),
        ("throws-n-huge", ["throws", "--n", "1000000000000", *jsonl], {}, "argument --n"),
        ("throws-n-word", ["throws", "--n", "many", *jsonl], {}, "argument --n"),
        ("throws-seed-5000-digits", ["throws", "--n", "3", "--seed", "1" + "0" * 5000, *jsonl],
         {}, "argument --seed: expected an integer"),
        ("campaign-throws-5000-digits", ["campaign", "--throws", "{tmp}/t.jsonl", *tmp_out],
         {"t.jsonl": HUGE_INT_THROW + "\n"},
         "t.jsonl:1: not valid JSON"),
        ("throws-seed-negative", ["throws", "--n", "3", "--seed", "-1", *jsonl], {},
         "argument --seed"),
        ("throws-out-directory", ["throws", "--n", "3", "--out", "{tmp}/adir"], {"adir": DIR},
         "--out: {tmp}/adir is a directory"),
        ("throws-out-no-parent", ["throws", "--n", "3", "--out", "{tmp}/no/t.jsonl"], {},
         "--out: {tmp}/no/t.jsonl: the directory"),
        ("campaign-n-negative", ["campaign", "--n", "-3", *tmp_out], {}, "argument --n"),
        ("campaign-workers-zero", ["campaign", "--n", "3", "--workers", "0", *tmp_out], {},
         "argument --workers"),
        ("campaign-out-is-a-file", ["campaign", "--n", "3", "--out", "{tmp}/afile"], afile,
         "--out: {tmp}/afile exists and is not a directory"),
        ("campaign-throws-bad-line", ["campaign", "--throws", "{tmp}/t.jsonl", *tmp_out],
         {"t.jsonl": _throw() + "\n" + _throw(velocity=[0, 0]) + "\n"},
         "t.jsonl:2.velocity: expected three"),
        ("campaign-throws-empty", ["campaign", "--throws", "{tmp}/t.jsonl", *tmp_out],
         {"t.jsonl": "\n\n"}, "t.jsonl: holds no throws"),
        ("campaign-throws-binary", ["campaign", "--throws", "{tmp}/t.jsonl", *tmp_out],
         {"t.jsonl": BINARY}, "t.jsonl: not a UTF-8 text file"),
        ("campaign-throws-in-robot", ["campaign", "--throws", "{tmp}/t.jsonl", *tmp_out],
         {"t.jsonl": _throw() + "\n" + _throw(position=[0, 0, 0.3]) + "\n"},
         "t.jsonl:2.position: the ball (radius 0.119 m) starts inside the robot"),
        ("campaign-distribution-file-bad", ["campaign", "--n", "2", "--distribution",
         "{tmp}/d.json", *tmp_out], {"d.json": _dist(gravity=-1)}, "d.json: gravity"),
        ("campaign-envelope-not-json", ["campaign", "--n", "2", "--envelope", "{tmp}/e.json",
         *tmp_out], {"e.json": "nope"}, "e.json: not valid JSON"),
        ("campaign-envelope-no-bins", ["campaign", "--n", "2", "--envelope", "{tmp}/e.json",
         *tmp_out], {"e.json": "{}"}, "--envelope: {tmp}/e.json: not an envelope.json"),
        ("oracle-workers-zero", ["oracle", "--n", "3", "--workers", "0", *tmp_out], {},
         "argument --workers"),
        ("oracle-n-zero", ["oracle", "--n", "0", *tmp_out], {}, "argument --n"),
        ("catch-out-is-a-file", ["catch", "--default", "lob", "--out", "{tmp}/afile"], afile,
         "--out: {tmp}/afile exists and is not a directory"),
        ("catch-fps-negative", ["catch", "--default", "lob", "--fps", "-1", *tmp_out], {},
         "argument --fps"),
        ("catch-fps-zero", ["catch", "--default", "lob", "--fps", "0", *tmp_out], {},
         "argument --fps"),
        ("catch-fps-nan", ["catch", "--default", "lob", "--fps", "nan", *tmp_out], {},
         "argument --fps: must be finite"),
        ("catch-fps-huge", ["catch", "--default", "lob", "--fps", "1e9", *tmp_out], {},
         "argument --fps"),
        ("catch-seed-word", ["catch", "--default", "lob", "--seed", "x", *tmp_out], {},
         "argument --seed"),
        ("catch-bad-config", ["catch", "--default", "lob", "--config", "{tmp}/c.toml",
         *tmp_out], {"c.toml": "[world]\ngravity = 1e12\n"}, "c.toml: world.gravity"),
        ("demo-fps-negative", ["demo", "--fps", "-1", *tmp_out], {}, "argument --fps"),
        ("demo-out-is-a-file", ["demo", "--out", "{tmp}/afile"], afile, "--out: {tmp}/afile"),
        ("render-ball-in-floor", ["render", "--ball", "0.5", "1", "-0.5", *tmp_out], {},
         "--ball.position: z must be above the floor"),
        ("render-ball-in-robot", ["render", "--ball", "0", "0", "0.3", *tmp_out], {},
         "--ball.position: the ball"),
        ("render-ball-nan", ["render", "--ball", "nan", "1", "1", *tmp_out], {},
         "argument --ball"),
        ("real-flights-rate-zero", ["experiment", "real-flights", "--data", "{tmp}/d",
         "--rate", "0", *tmp_out], {"d": DIR}, "argument --rate"),
        ("real-flights-noise-negative", ["experiment", "real-flights", "--data", "{tmp}/d",
         "--noise", "-1", *tmp_out], {"d": DIR}, "argument --noise"),
        ("real-flights-frequency-zero", ["experiment", "real-flights", "--data", "{tmp}/d",
         *tmp_out], {"d": DIR, "d/r.tsv": TSV.format(f=0)}, "r.tsv: header: FREQUENCY must be"),
        ("real-flights-frequency-nan", ["experiment", "real-flights", "--data", "{tmp}/d",
         *tmp_out], {"d": DIR, "d/r.tsv": TSV.format(f="nan")}, "r.tsv: header: FREQUENCY"),
        ("real-flights-inf-tsv", ["experiment", "real-flights", "--data", "{tmp}/d",
         *tmp_out], {"d": DIR, "d/r.tsv": TSV.format(f=100).replace("0\t1\t2", "0\tinf\t2")},
         "r.tsv:4: values must be finite"),
        ("real-flights-binary-csv", ["experiment", "real-flights", "--data", "{tmp}/d",
         *tmp_out], {"d": DIR, "d/r.csv": BINARY}, "r.csv: not a UTF-8 text file"),
        ("real-flights-inf-csv", ["experiment", "real-flights", "--data", "{tmp}/d",
         *tmp_out], {"d": DIR, "d/r.csv": "t,x,y,z\n0,1,2,3\n0.1,inf,2,3\n"},
         "r.csv:3: x, y, z must be finite"),
        ("real-flights-gravity-uncalibrated", ["experiment", "real-flights", "--data",
         "{tmp}/d", "--gravity", "fit", *tmp_out], {"d": DIR}, "--gravity: applies to the"),
        ("real-flights-gravity-unknown", ["experiment", "real-flights", "--data", "{tmp}/d",
         "--calibrated", "--gravity", "some", *tmp_out], {"d": DIR}, "argument --gravity"),
        ("real-flights-no-data", ["experiment", "real-flights", "--data", "{tmp}/d",
         *tmp_out], {"d": DIR}, "--data: {tmp}/d: no .tsv or .csv recordings"),
        ("envelope-n-per-bin-zero", ["experiment", "envelope", "--n-per-bin", "0", *tmp_out],
         {}, "argument --n-per-bin"),
        ("envelope-top-speed-nan", ["experiment", "envelope", "--top-speed", "nan", *tmp_out],
         {}, "argument --top-speed"),
        ("envelope-top-speed-low", ["experiment", "envelope", "--top-speed", "1", *tmp_out],
         {}, "--top-speed"),
        ("sweep-n-negative", ["experiment", "sweep", "--n", "-3", *tmp_out], {},
         "argument --n"),
        ("sweep-stiffness-negative", ["experiment", "sweep", "--stiffness", "-5", *tmp_out],
         {}, "argument --stiffness"),
        ("sweep-workers-zero", ["experiment", "sweep", "--workers", "0", *tmp_out], {},
         "argument --workers"),
        ("mismatch-drag-zero", ["experiment", "mismatch", "--drag-scales", "0", *tmp_out], {},
         "argument --drag-scales: must be in (0, 10], got 0"),
        ("mismatch-drag-negative", ["experiment", "mismatch", "--drag-scales", "1,-1",
         *tmp_out], {}, "argument --drag-scales: must be in (0, 10], got -1"),
        ("mismatch-drag-word", ["experiment", "mismatch", "--drag-scales", "abc", *tmp_out], {},
         "argument --drag-scales: expected a number, got 'abc'"),
        ("mismatch-drag-empty", ["experiment", "mismatch", "--drag-scales", "", *tmp_out], {},
         "argument --drag-scales: expected comma-separated numbers"),
        ("mismatch-spin-negative", ["experiment", "mismatch", "--spin-rps", "-1", *tmp_out],
         {}, "argument --spin-rps: must be in [0, 30], got -1"),
        ("mismatch-drag-twins", ["experiment", "mismatch", "--drag-scales", "1,1.0000001",
         *tmp_out], {}, "values too close to tell apart"),
        ("mismatch-estimator-unknown", ["experiment", "mismatch", "--estimators",
         "drag_ekf,kalman", *tmp_out], {}, "argument --estimators: expected one of"),
        ("prediction-throws-zero", ["experiment", "prediction", "--throws", "0", *tmp_out],
         {}, "argument --throws"),
        ("drop-test-speed-zero", ["drop-test", "--speeds", "0"], {}, "argument --speeds"),
        ("drop-test-speed-huge", ["drop-test", "--speeds", "1e6"], {}, "argument --speeds"),
        ("impact-test-speed-negative", ["impact-test", "--speeds", "-1"], {},
         "argument --speeds"),
        ("impact-test-mismatch-too-big", ["impact-test", "--mismatches", "5"], {},
         "--mismatches: must be below --moving-speed"),
        ("lut-dir-is-a-file", ["lut", "build", "--dir", "{tmp}/afile"], afile,
         "--dir: {tmp}/afile exists and is not a directory"),
        ("plot-manipulability-out-file", ["plot", "manipulability", "--out", "{tmp}/afile"],
         afile, "--out: {tmp}/afile exists"),
        ("plot-manipulability-x-inf", ["plot", "manipulability", "--x", "inf", *tmp_out], {},
         "argument --x"),
        ("plot-envelopes-not-json", ["plot", "envelopes", "{tmp}/e.json", "--out",
         "{tmp}/e.png"], {"e.json": BINARY}, "e.json: not a UTF-8 text file"),
        ("plot-envelopes-no-bins", ["plot", "envelopes", "{tmp}/e.json", "--out",
         "{tmp}/e.png"], {"e.json": "[]"}, "e.json: not an envelope.json"),
        ("plot-envelopes-labels", ["plot", "envelopes", "{tmp}/e.json", "--labels", "a", "b",
         "--out", "{tmp}/e.png"], {"e.json": "{}"}, "--labels: need one per envelope"),
        ("make-videos-out-file", ["make-videos", "--out", "{tmp}/afile"], afile,
         "--out: {tmp}/afile exists"),
        ("make-videos-bad-config", ["make-videos", "--config", "{tmp}/c.toml", *tmp_out],
         {"c.toml": "[cameras]\nwidth = 9223372036854775807\n"}, "c.toml: cameras.width"),
        ("config-dev-zero", ["coverage", "--config", "/dev/zero"], {},
         "/dev/zero: not a regular file"),
        ("throw-dev-zero", ["catch", "--throw", "/dev/zero", *tmp_out], {},
         "/dev/zero: not a regular file"),
        ("throws-dev-zero", ["campaign", "--throws", "/dev/zero", *tmp_out], {},
         "/dev/zero: not a regular file"),
        ("distribution-dev-null", ["throws", "--distribution", "/dev/null", "--n", "2", *jsonl],
         {}, "/dev/null: not a regular file"),
        ("calib-dev-zero", ["track", "--left", "l.mp4", "--right", "r.mp4", "--calib",
         "/dev/zero", "--out", "{tmp}/t.csv"], {}, "/dev/zero"),
        ("unknown-command", ["fly"], {}, "argument command: invalid choice: 'fly'"),
        ("no-command", [], {}, "required: command"),
        ("unknown-flag", ["catch", "--default", "lob", "--speed", "3", *tmp_out], {},
         "unrecognized arguments: --speed"),
        ("missing-required-flag", ["catch", "--default", "lob"], {}, "--out"),
    ]  # fmt: skip
    yield from rows


def _calibration_rows(good: str):
    """``track --calib c.yaml`` with a bad calibration (read before the videos)."""
    matrix = good.index("M1: !!opencv-matrix")
    after = good.index("D1:", matrix)
    cases = [
        ("calib-m1-scalar", good[:matrix] + "M1: 5\n" + good[after:],
         "c.yaml: M1 must be an OpenCV matrix"),
        ("calib-width-int64", good.replace("image_width: 1280", "image_width: 9223372036854775807"),
         "c.yaml: image_width must be <= 16384"),
        ("calib-width-string", good.replace("image_width: 1280", "image_width: wide"),
         "c.yaml: image_width must be a positive integer"),
        ("calib-width-zero", good.replace("image_width: 1280", "image_width: 0"),
         "c.yaml: image_width must be a positive integer"),
        ("calib-missing-keys", "%YAML:1.0\n---\nimage_width: 1280\n", "c.yaml: missing key"),
        ("calib-binary", BINARY, "c.yaml: not a readable OpenCV"),
        ("calib-garbage", "not yaml at all: [", "c.yaml: not a readable"),
        ("calib-directory", DIR, "c.yaml: a directory"),
    ]  # fmt: skip
    argv = ["track", "--left", "{tmp}/l.mp4", "--right", "{tmp}/r.mp4", "--calib",
            "{tmp}/c.yaml", "--out", "{tmp}/track.csv"]  # fmt: skip
    for name, content, expected in cases:
        yield name, argv, {"c.yaml": content}, expected
    videos = {"c.yaml": good, "l.mp4": BINARY, "r.mp4": BINARY}
    yield "track-binary-video", argv, videos, "l.mp4: cannot open video"
    yield "track-video-directory", argv, {"c.yaml": good, "l.mp4": DIR}, "l.mp4"
    send = [*argv, "--send"]
    yield "track-send-no-port", [*send, "localhost"], {}, "argument --send"
    yield "track-send-port-word", [*send, "localhost:abc"], {}, "argument --send"
    yield "track-send-port-huge", [*send, "localhost:99999999"], {}, "argument --send"
    out_dir = [*argv[:-1], "{tmp}/adir"]
    yield "track-out-directory", out_dir, {"adir": DIR}, "--out: {tmp}/adir is a directory"


ROWS = [*_config_rows(), *_throw_rows(), *_distribution_rows(), *_flag_rows()]


@pytest.fixture(scope="module")
def good_calibration(tmp_path_factory) -> str:
    from ballcatch.config import ScenarioConfig
    from ballcatch.perception.calibration import save_stereo_calibration
    from ballcatch.perception.camera import stereo_rig

    path = tmp_path_factory.mktemp("calib") / "good.yaml"
    save_stereo_calibration(stereo_rig(ScenarioConfig().cameras), path)
    return path.read_text()


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("BALLCATCH_CACHE", str(tmp_path_factory.mktemp("cache")))


def _write(tmp: Path, files: dict) -> None:
    for name, content in files.items():
        path = tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if content is DIR:
            path.mkdir(exist_ok=True)
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)


def _tree(tmp: Path) -> set[str]:
    return {str(p.relative_to(tmp)) for p in tmp.rglob("*")}


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)  # argparse's own errors too: no SystemExit
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _check(tmp: Path, argv: list[str], files: dict, expected: str, capsys) -> None:
    _write(tmp, files)
    before = _tree(tmp)
    argv = [a.replace("{tmp}", str(tmp)) for a in argv]
    code, out, err = _run(argv, capsys)
    lines = err.splitlines()
    assert code == 2, (argv, out, err)
    assert len(lines) == 1, err
    assert lines[0].startswith("ballcatch: error: "), err
    assert expected.replace("{tmp}", str(tmp)) in lines[0], lines[0]
    assert "Traceback" not in err + out
    assert _tree(tmp) == before, "something was written"


@pytest.mark.parametrize(("argv", "files", "expected"), [r[1:] for r in ROWS],
                         ids=[r[0] for r in ROWS])  # fmt: skip
def test_a_bad_input_is_one_clear_line_and_exit_2(tmp_path, capsys, argv, files, expected):
    _check(tmp_path, argv, files, expected, capsys)


def test_bad_calibration_files(tmp_path, capsys, good_calibration):
    """The calibration rows (their content comes from a written calibration)."""
    rows = list(_calibration_rows(good_calibration))
    for k, (name, argv, files, expected) in enumerate(rows):
        tmp = tmp_path / f"row{k}"
        tmp.mkdir()
        try:
            _check(tmp, argv, files, expected, capsys)
        except AssertionError as error:
            raise AssertionError(f"{name}: {error}") from None


def test_the_rows_are_distinct_and_many():
    names = [r[0] for r in ROWS]
    assert len(names) == len(set(names))
    assert len(names) >= 100


def test_no_traceback_at_the_real_entry_point(tmp_path):
    """One row through a real process: the console entry point prints one line, exits 2."""
    bad = tmp_path / "c.toml"
    bad.write_text("[" * 200_000)
    src = str(Path(__import__("ballcatch").__file__).parents[1])
    env = {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}
    done = subprocess.run(
        [sys.executable, "-m", "ballcatch.cli", "coverage", "--config", str(bad)],
        capture_output=True, text=True, env=env, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("ballcatch: error: ")
    assert "Traceback" not in done.stderr


JUNK = ["x", "", "☃☃☃", -1e308, 1e308, 10**30, -(10**30), [], [1] * 5, {}, {"a": 1}, True,
        None, math.nan, -math.inf, 0, -1, 1e-320, [math.nan] * 3, ["a", "b", "c"], 2**63,
        2**64]  # fmt: skip


def test_junk_in_every_field_is_a_config_error_naming_it():
    """Every field of the scenario, a distribution and a throw, given each junk value: a
    `ConfigError` (or accepted where the value fits), never another exception."""
    from ballcatch.config import ConfigError, ConfigModel, ScenarioConfig, config_from_dict
    from ballcatch.sim.distributions import CLOSE, PAPER, ThrowDistribution
    from ballcatch.sim.throws import throw_from_dict

    cfg = ScenarioConfig()
    for section in type(cfg).model_fields:
        sub = getattr(cfg, section)
        names = list(type(sub).model_fields) if isinstance(sub, ConfigModel) else []
        for value in JUNK:
            for data in [{section: value}] + [{section: {n: value}} for n in names]:
                try:
                    config_from_dict(data)
                except ConfigError as error:  # the field, or the one it must agree with
                    assert error.field_path, (data, error)
    spun = {**CLOSE.to_dict(), "spin_rps": [0.0, 3.0], "spin_tilt_deg": 10.0}
    for base in (PAPER.to_dict(), CLOSE.to_dict(), spun):
        for key in base:
            for value in JUNK:
                try:
                    ThrowDistribution.from_dict({**base, key: value}, "d.json")
                except ConfigError as error:
                    assert key in str(error), (key, value, error)
    for key in ("position", "velocity", "angular_velocity", "ball", "spin"):
        for value in JUNK:
            try:
                throw_from_dict({**GOOD_THROW, key: value})
            except ConfigError as error:
                assert key in str(error), (key, value, error)
