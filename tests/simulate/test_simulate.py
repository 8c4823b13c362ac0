"""``spacegen simulate``: motion files, splines, the output CSV, the plot, the errors."""

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from generator import build
from generator import simulate as S
from generator.cli import main
from generator.model import bundled_model_path, load_model
from generator.rotations import trunk_angles
from generator.simulate import integrators as I
from tests.conftest import ROOT, generated

EXPECTED_COLUMNS = (["t", "M00", "M01", "M02", "M03", "M10", "M11", "M12", "M13", "M20", "M21", "M22", "M23",
                     "wx", "wy", "wz", "vx", "vy", "vz", "comx", "comy", "comz", "hx", "hy", "hz"])


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A build cache of this module's own, so the first-use generation is exercised."""
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(autouse=True)
def _cache_env(cache, monkeypatch):
    monkeypatch.setenv("SPACEGEN_CACHE", str(cache))


def q_of_t(t):
    return 0.8 * np.sin(4 * t) + 0.3 * t


def write_motion(path, t, cols: dict, header=None):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        names = header or ["t", *cols]
        w.writerow(names)
        for k in range(len(t)):
            w.writerow([repr(float(t[k]))] + [repr(float(cols[c][k])) for c in names[1:]])


def run_cli(args, cwd):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "generator.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_cli_end_to_end(tmp_path, cache):
    t = np.linspace(0.0, 1.0, 101)
    write_motion(tmp_path / "m.csv", t, {"q1": q_of_t(t)})
    res = run_cli(["simulate", "two_link", "--motion", "m.csv", "--twist", "0,0,2,0.1,0,1",
                   "--out", "traj.csv", "--plot", "fig.png"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    assert "rk4" in res.stdout and "100 steps of 0.01 s" in res.stdout
    with open(tmp_path / "traj.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == EXPECTED_COLUMNS
    data = np.array(rows[1:], float)
    assert data.shape == (101, 25)
    assert np.allclose(np.diff(data[:, 0]), 0.01, rtol=0, atol=1e-12)
    assert np.allclose(data[0, 1:13], np.eye(4)[:3].ravel()) and np.allclose(data[0, 13:19], [0, 0, 2, 0.1, 0, 1])
    assert (tmp_path / "fig.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # against an independent path: exact analytic limb samples straight into the C loop
    gen = generated("two_link")
    _, ci = build.load_with_integrators(gen.model, gen.files)

    def exact(ts, side):
        return np.stack([q_of_t(ts), 3.2 * np.cos(4 * ts) + 0.3, -12.8 * np.sin(4 * ts)], axis=1)[:, :, None]
    ref, _, _ = ci.simulate("rk4", np.eye(4), [0, 0, 2, 0.1, 0, 1], I.step_samples(exact, 100, 0.01), 0.01)
    assert np.abs(data[:, 1:] - ref).max() < 1e-4  # the spline of q vs exact derivatives

    # a second run reuses the cached C (no generation message), unless someone edited the
    # generator in between (the cache key hashes its sources)
    key = build.generator_digest()
    res2 = run_cli(["simulate", "two_link", "--motion", "m.csv", "--method", "taylor2", "--out", "t2.csv"], tmp_path)
    assert res2.returncode == 0, res2.stderr
    if key == build.generator_digest():
        assert "generating" not in res2.stderr
    d2 = np.loadtxt(tmp_path / "t2.csv", delimiter=",", skiprows=1)
    assert d2.shape == (101, 25)


def test_derivative_columns_are_used_exactly(tmp_path):
    model = load_model("two_link")
    t = np.linspace(0.0, 0.5, 11)
    q, qd, qdd = np.sin(3 * t), 3 * np.cos(3 * t), -9 * np.sin(3 * t)
    write_motion(tmp_path / "m.csv", t, {"q1": q, "q1_d": qd, "q1_dd": qdd})
    m = S.read_motion(tmp_path / "m.csv", model)
    assert m.given == {"q1": "q,qd,qdd"}
    got = m(t)
    assert np.abs(got[:, 0, 0] - q).max() < 1e-14
    assert np.abs(got[:, 1, 0] - qd).max() < 1e-12
    assert np.abs(got[:, 2, 0] - qdd).max() < 1e-10
    mid = 0.5 * (t[1:] + t[:-1])
    assert np.abs(m(mid)[:, 2, 0] + 9 * np.sin(3 * mid)).max() < 1e-3  # quintic Hermite in between
    write_motion(tmp_path / "m2.csv", t, {"q1": q, "q1_d": qd})
    assert S.read_motion(tmp_path / "m2.csv", model).given == {"q1": "q,qd"}


def test_spline_of_q_only():
    model = load_model("two_link")
    t = np.linspace(0.0, 1.0, 101)
    m = S.motion_from_arrays(model, t, np.sin(3 * t)[:, None])
    tt = np.linspace(0.05, 0.95, 333)
    got = m(tt)
    assert np.abs(got[:, 0, 0] - np.sin(3 * tt)).max() < 1e-10
    assert np.abs(got[:, 1, 0] - 3 * np.cos(3 * tt)).max() < 1e-7
    assert np.abs(got[:, 2, 0] + 9 * np.sin(3 * tt)).max() < 1e-5
    # smoothing: noise of 1e-3 is filtered out of qdd
    rng = np.random.default_rng(0)
    noisy = np.sin(3 * t) + 1e-3 * rng.normal(size=t.size)
    rough = S.motion_from_arrays(model, t, noisy[:, None])(tt)[:, 2, 0]
    smooth = S.motion_from_arrays(model, t, noisy[:, None], smooth=1e-3)(tt)[:, 2, 0]
    assert np.abs(smooth + 9 * np.sin(3 * tt)).max() < 0.2 * np.abs(rough + 9 * np.sin(3 * tt)).max()


def test_simulate_api_matches_the_c_loop():
    gen = generated("two_link")
    model = gen.model
    t = np.linspace(0.0, 0.4, 41)
    m = S.motion_from_arrays(model, t, q_of_t(t)[:, None])
    M0 = np.eye(4)
    M0[:3, 3] = [1, 2, 3]
    traj = S.simulate(model, m, dt=0.004, method="rk4", M01=M0, W01=[0.1, 0.2, 0.3, 0, 0, 1], files=gen.files)
    assert traj.rows.shape == (101, 25)
    _, ci = build.load_with_integrators(model, gen.files)
    rows, _, _ = ci.simulate("rk4", M0, [0.1, 0.2, 0.3, 0, 0, 1], I.step_samples(m, 100, 0.004), 0.004)
    assert np.array_equal(traj.rows[:, 1:], rows)
    assert np.allclose(traj.M01[0], M0)


def test_trunk_angles():
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(1)
    for _ in range(20):
        som, tilt, twist = rng.uniform(-3, 3), rng.uniform(-1.4, 1.4), rng.uniform(-3, 3)
        R = Rotation.from_euler("YXZ", [som, tilt, twist]).as_matrix()  # intrinsic y, x', z''
        M = np.eye(4)
        M[:3, :3] = R
        assert np.allclose(trunk_angles(M[None])[0], [som, tilt, twist])
    # unwrapped: a steady twist of three turns
    a = np.linspace(0, 6 * np.pi, 200)
    Ms = np.zeros((200, 4, 4))
    Ms[:, :3, :3] = Rotation.from_euler("z", a[:, None]).as_matrix()
    assert np.allclose(trunk_angles(Ms)[:, 2], a)


GOOD = {"t": np.linspace(0, 0.1, 11), "q1": np.linspace(0, 0.2, 11)}


def _err(capsys, args):
    try:
        rc = main(args)
    except SystemExit as exit_:   # refused by the argument parser
        rc = exit_.code
    cap = capsys.readouterr()
    assert rc == 2, (rc, cap.out, cap.err)
    assert "Traceback" not in cap.err
    lines = [ln for ln in cap.err.splitlines() if not ln.startswith("spacegen: generating the C of")]
    assert lines and all(ln.startswith("spacegen: error: ") for ln in lines), cap.err
    return "\n".join(lines)


@pytest.mark.parametrize("case, header, rows, expect", [
    ("missing", ["t"], None, r"missing columns for the joint coordinates q1"),
    ("unknown_without_q", ["t", "q1", "q2_d"], None, r"unknown column 'q2_d'"),
    ("instead", ["t", "q2", "q2_d"], None, r"missing columns for the joint coordinates q1 of model 'two_link'"
                                         r" \(the file has q2, q2_d instead\)"),
    ("unknown_d", ["t", "q1", "qq1_d"], None, r"unknown column 'qq1_d' \(did you mean q1_d\?\)"),
    ("no_t", ["time", "q1"], None, r"no time column 't'"),
    ("dd_only", ["t", "q1", "q1_dd"], None, r"column q1_dd needs q1_d"),
])
def test_motion_header_errors(tmp_path, capsys, case, header, rows, expect):
    import re
    path = tmp_path / f"{case}.csv"
    cols = {h: np.linspace(0, 1, 11) for h in header}
    cols["t"] = GOOD["t"]
    cols.setdefault("time", GOOD["t"])
    write_motion(path, GOOD["t"], cols, header=header)
    err = _err(capsys, ["simulate", "two_link", "--motion", str(path), "--out", str(tmp_path / "o.csv")])
    assert str(path) in err and re.search(expect, err), err
    assert not (tmp_path / "o.csv").exists()


def _lines(tmp_path, name, lines):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


@pytest.mark.parametrize("case, lines, expect", [
    ("not_increasing", ["t,q1", "0,0", "0.01,0", "0.02,0", "0.02,0", "0.04,0", "0.05,0", "0.06,0"],
     "line 5, column t: time does not increase"),
    ("nan", ["t,q1", "0,0", "0.01,0", "0.02,nan", "0.03,0", "0.04,0", "0.05,0"],
     "line 4, column q1: not a finite number"),
    ("text", ["t,q1", "0,0", "0.01,zero", "0.02,0", "0.03,0", "0.04,0", "0.05,0"],
     "line 3, column q1: not a number: 'zero'"),
    ("few", ["t,q1", "0,0", "0.01,0", "0.02,0"], "3 samples, at least 6 are needed"),
    ("ragged", ["t,q1", "0,0", "0.01"], "line 3: 1 fields, the header has 2"),
    ("empty", ["# nothing"], "empty file"),
])
def test_motion_value_errors(tmp_path, capsys, case, lines, expect):
    path = _lines(tmp_path, f"{case}.csv", lines)
    err = _err(capsys, ["simulate", "two_link", "--motion", str(path), "--out", str(tmp_path / "o.csv")])
    assert f"{path}: " in err and expect in err, err


def test_argument_errors(tmp_path, capsys):
    t = np.linspace(0, 0.1, 11)
    path = tmp_path / "m.csv"
    write_motion(path, t, {"q1": t})
    out = str(tmp_path / "o.csv")
    base = ["simulate", "two_link", "--motion", str(path), "--out", out]
    assert "--pose: expected 16" in _err(capsys, base + ["--pose", "1,0,0"])
    assert "--pose: the rotation block is not a rotation" in _err(
        capsys, base + ["--pose", "2,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1"])
    assert "--pose: the bottom row" in _err(capsys, base + ["--pose", "1,0,0,0,0,1,0,0,0,0,1,0,0,0,1,1"])
    assert "--twist: expected 6" in _err(capsys, base + ["--twist", "1,2"])
    assert "--twist: 'a,b,c,d,e,f' is not a list of numbers" in _err(capsys, base + ["--twist", "a,b,c,d,e,f"])
    assert "longer than the motion" in _err(capsys, base + ["--dt", "1"])
    assert "--dt must be a positive" in _err(capsys, base + ["--dt", "0"])
    assert "no such file" in _err(capsys, ["simulate", "two_link", "--motion", str(tmp_path / "nope.csv"),
                                           "--out", out])
    assert "gymnast" in _err(capsys, ["simulate", "--motion", str(path), "--out", out])  # default model
    assert "use a larger --dt" in _err(capsys, base + ["--dt", "1e-10"])          # refused before allocating
    assert "the simulation diverged" in _err(capsys, base + ["--twist=1e4,1e4,1e4,0,0,0"])   # rk4 unstable
    assert "is a folder; give a file name for the plot" in _err(capsys, base + ["--plot", str(tmp_path)])
    assert "must end with one of .png" in _err(capsys, base + ["--plot", str(tmp_path / "p.xyz")])
    assert "is a folder; give a file name for the trajectory" in _err(
        capsys, ["simulate", "two_link", "--motion", str(path), "--out", str(tmp_path)])
    assert "--twist: the values must be within" in _err(capsys, base + ["--twist=0,0,0,0,0,1e300"])
    assert "--pose: the position must be within" in _err(
        capsys, base + ["--pose=1,0,0,1e300,0,1,0,0,0,0,1,0,0,0,0,1"])
    assert "--out names the same file as the input --motion" in _err(
        capsys, ["simulate", "two_link", "--motion", str(path), "--out", str(path)])
    assert "--plot names the same file as the output --out" in _err(capsys, base + ["--plot", str(tmp_path / "o.png"),
                                                                          "--out", str(tmp_path / "o.png")])
    assert "argument --out: an empty path" in _err(capsys, ["simulate", "two_link", "--motion", str(path), "--out", ""])
    assert "argument --plot: an empty path" in _err(capsys, base + ["--plot", ""])
    model = tmp_path / "model.toml"
    model.write_text(Path(str(bundled_model_path("two_link"))).read_text())
    kept = model.read_text()
    assert "--out names the same file as the input MODEL" in _err(
        capsys, ["simulate", str(model), "--motion", str(path), "--out", str(model)])
    assert model.read_text() == kept
    assert not Path(out).exists() and not list(tmp_path.glob(".*"))


def test_step_counts_too_large_are_short_numbers_and_say_where_the_step_came_from(tmp_path, capsys):
    t = np.linspace(0, 1, 101)
    path = tmp_path / "m.csv"
    write_motion(path, t, {"q1": 0.8 * np.sin(2 * np.pi * t)})
    out = tmp_path / "o.csv"
    msg = _err(capsys, ["simulate", "two_link", "--motion", str(path), "--dt", "1e-300", "--out", str(out)])
    assert "--dt 1e-300 s gives 1e+300 steps over 1 s, about 4.72e+293 GB" in msg and len(msg) < 200, msg
    huge = _lines(tmp_path, "huge.csv", ["t,q1", "0,0", "0.1,0.01", "0.2,0.02", "0.3,0.03", "0.4,0.04", "0.5,0.05",
                                         "0.6,0.06", "1e300,0.1"])
    msg = _err(capsys, ["simulate", "two_link", "--motion", str(huge), "--out", str(out)])
    assert (f"the median sample step of {huge} (0.1 s) gives 1e+301 steps over 1e+300 s" in msg
            and "give a larger --dt" in msg and "--dt 0.1" not in msg and len(msg) < 250), msg
    msg = _err(capsys, ["simulate", "two_link", "--motion", str(huge), "--dt", "1e-10", "--out", str(out)])
    assert "--dt 1e-10 s gives more than 1e+308 steps over 1e+300 s" in msg and "use a larger --dt" in msg, msg
    assert not out.exists()


def test_taylor2_steps_too_long_for_a_rotation_are_refused(tmp_path, capsys):
    """At 20 rad per step taylor2's polar factor no longer converges: the flight must
    not be written with poses that are not rotations (rk4 keeps them at such steps)."""
    t = np.linspace(0, 0.5, 11)
    path = tmp_path / "m.csv"
    write_motion(path, t, {"q1": 0 * t})
    out = tmp_path / "o.csv"
    args = ["simulate", "two_link", "--motion", str(path), "--out", str(out), "--twist", "0,0,400,0,0,0",
            "--dt", "0.05"]
    msg = _err(capsys, args + ["--method", "taylor2"])
    assert "taylor2: the trunk pose is no longer a rotation from step 1" in msg and "20 rad per step" in msg
    assert not out.exists()
    assert main(args + ["--method", "rk4"]) == 0
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    R = rows[:, 1:13].reshape(-1, 3, 4)[:, :, :3]
    assert np.max(np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3))) < 1e-12


def test_pose_option_is_the_initial_pose(tmp_path, capsys):
    from scipy.spatial.transform import Rotation
    t = np.linspace(0, 0.1, 11)
    write_motion(tmp_path / "m.csv", t, {"q1": 0 * t})
    M = np.eye(4)
    M[:3, :3] = Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix()
    M[:3, 3] = [1, 2, 3]
    pose = ",".join(repr(float(v)) for v in M.ravel())
    rc = main(["simulate", "two_link", "--motion", str(tmp_path / "m.csv"), "--dt", "0.005", f"--pose={pose}",
               "--out", str(tmp_path / "o.csv")])
    assert rc == 0, capsys.readouterr().err
    d = np.loadtxt(tmp_path / "o.csv", delimiter=",", skiprows=1)
    assert d.shape == (21, 25)
    assert np.abs(d[0, 1:13] - M[:3].ravel()).max() < 1e-15
    # no twist, joints at rest: the body falls without turning
    assert np.abs(d[:, 1:13][:, [0, 1, 2, 4, 5, 6, 8, 9, 10]] - M[:3, :3].ravel()).max() < 1e-12
    assert np.allclose(d[:, 21] - d[0, 21], -0.5 * 9.81 * d[:, 0] ** 2, atol=1e-12)


def test_jumping_qdd_matches_F(tmp_path):
    """q and qd of a piecewise constant qdd (the optimal-control controls) as a motion file:
    the cubic Hermite spline is exact, each step takes qdd from the right at its start and
    from the left at its end, so the simulation equals stepping F = ode_rk4."""
    gen = generated("two_link")
    model = gen.model
    _, ci = build.load_with_integrators(model, gen.files)
    rng = np.random.default_rng(8)
    u = rng.uniform(-40, 40, 6)
    h, sub = 0.01, 5
    x = np.concatenate([np.eye(4)[:3].ravel(), [0.2, 0.5, 3.0, 0.1, 0.0, 2.0], [0.3], [-1.0]])
    ts, qs, qds, xs = [0.0], [x[18]], [x[19]], [x]
    for k, uk in enumerate(u):
        for s in range(sub):
            x = ci.ode_rk4(x, [uk], h)
            xs.append(x)
            ts.append((k * sub + s + 1) * h)
            qs.append(x[18])
            qds.append(x[19])
    write_motion(tmp_path / "m.csv", np.array(ts), {"q1": np.array(qs), "q1_d": np.array(qds)})
    motion = S.read_motion(tmp_path / "m.csv", model)
    at = 0.05 * np.arange(1, 6)
    right, left = motion(at, "right")[:, 2, 0], motion(at, "left")[:, 2, 0]
    assert np.allclose(left, u[:5], atol=1e-6) and np.allclose(right, u[1:], atol=1e-6)
    traj = S.simulate(model, motion, method="rk4", W01=xs[0][12:18], files=gen.files)
    assert traj.dt == h and len(traj.t) == len(xs)
    ref = np.array(xs)
    assert np.abs(traj.rows[:, 1:13] - ref[:, :12]).max() < 1e-9
    assert np.abs(traj.rows[:, 13:19] - ref[:, 12:18]).max() < 1e-8


@pytest.mark.slow
def test_example_round_trip(tmp_path):
    """The optimal-control example (a few iterations on a coarse grid) runs, and its motion
    file re-simulated through the C gives the angles it checked with F."""
    import re
    res = subprocess.run([sys.executable, str(ROOT / "examples" / "twisting_somersault.py"), "--quiet",
                          "--intervals", "6", "--max-iter", "3", "--motion", "m.csv"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert "Traceback" not in res.stderr, res.stderr
    out = res.stdout
    assert re.search(r"IPOPT: \w+ after \d+ iterations in [\d.]+ s", out), out
    assert "Ipopt" not in out and "*****" not in out, "--quiet still prints IPOPT's banner"
    assert re.search(r"final: somersault [-\d.]+ deg, tilt [-\d.]+ deg, twist [-\d.]+ deg", out), out
    check = [float(v) for v in re.search(r"check with 10 rk4 steps per interval: somersault ([-\d.]+) deg, "
                                         r"tilt ([-\d.]+) deg, twist ([-\d.]+) deg", out).groups()]
    twist = re.search(r"--twist (\S+)", out).group(1)
    gen = generated("gymnast")
    motion = S.read_motion(tmp_path / "m.csv", gen.model)
    traj = S.simulate(gen.model, motion, W01=S.parse_twist(twist), files=gen.files)
    assert len(traj.t) == 61
    final = np.degrees(trunk_angles(traj.M01)[-1])
    assert np.abs(final - check).max() < 0.011, (final, check)


@pytest.mark.parametrize("args, message", [
    (["--intervals", "2"], "--intervals 2: at least 3 are needed"),
    (["--duration", "-1"], "--duration -1.0: the flight time must be a positive number"),
    (["--duration", "inf"], "--duration inf"),
    (["--module", "nosuch"], "--module nosuch: cannot import it"),
    (["--motion", "nodir/m.csv"], "nodir does not exist"),
    (["--motion", str(ROOT / "generated" / "gymnast" / "gymnast_casadi.py")], "an input of this example"),
])
def test_example_refuses_bad_options_before_solving(tmp_path, args, message):
    res = subprocess.run([sys.executable, "-B", str(ROOT / "examples" / "twisting_somersault.py"), "--quiet",
                          *args], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.startswith("twisting_somersault.py: error: ") and message in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and res.stdout == ""


def test_the_default_model_file_is_an_input_too(tmp_path, capsys, monkeypatch):
    """With MODEL left out, a file called gymnast in the current folder is the model: --out
    may not overwrite it."""
    monkeypatch.chdir(tmp_path)
    text = (ROOT / "generator" / "models" / "two_link.toml").read_text()
    (tmp_path / "gymnast").write_text(text, encoding="utf-8")
    t = np.linspace(0, 0.1, 11)
    write_motion(tmp_path / "m.csv", t, {"q1": t})
    assert "--out names the same file as the input MODEL" in _err(
        capsys, ["simulate", "--motion", "m.csv", "--out", "gymnast"])
    assert (tmp_path / "gymnast").read_text() == text


# ------------------------------------------------------------------ issue 13: nothing lost, plausible input

def _motion_and_old_outputs(tmp_path):
    t = np.linspace(0.0, 1.0, 101)
    write_motion(tmp_path / "m.csv", t, {"q1": q_of_t(t)})
    (tmp_path / "P.csv").write_text("old trajectory\n", encoding="utf-8")
    (tmp_path / "P.png").write_bytes(b"old plot")
    return ["simulate", "two_link", "--motion", str(tmp_path / "m.csv"), "--out", str(tmp_path / "P.csv"),
            "--plot", str(tmp_path / "P.png")]


def _kept(tmp_path):
    assert (tmp_path / "P.csv").read_text() == "old trajectory\n"
    assert (tmp_path / "P.png").read_bytes() == b"old plot"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["P.csv", "P.png", "m.csv"]


def test_plot_without_matplotlib_is_refused_before_the_flight(tmp_path, capsys, monkeypatch):
    import generator.cli.simulate as cli_simulate

    args = _motion_and_old_outputs(tmp_path)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    ran = []
    monkeypatch.setattr(cli_simulate, "compiled", lambda *a, **k: ran.append(1))
    err = _err(capsys, args)
    assert err == ("spacegen: error: --plot needs matplotlib, which is not installed: pip install"
                   " 'spacegen[plot]' (or leave out --plot)")
    assert not ran, "the C was prepared before the plot was refused"
    _kept(tmp_path)


@pytest.mark.parametrize("how", ["write-protected", "rename", "draw", "write"])
def test_a_plot_that_cannot_be_written_keeps_the_old_trajectory(tmp_path, capsys, monkeypatch, how):
    """Issue 13: the CSV and the plot are replaced together or not at all."""
    args = _motion_and_old_outputs(tmp_path)
    if how == "write-protected":
        (tmp_path / "P.png").chmod(0o444)
    elif how == "rename":
        real = os.replace
        monkeypatch.setattr(os, "replace", lambda s, d: (_ for _ in ()).throw(OSError(28, "No space left on device"))
                            if Path(d).name == "P.png" else real(s, d))
    elif how == "draw":
        from matplotlib.figure import Figure
        monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: (_ for _ in ()).throw(ValueError("bad")))
    elif how == "write":
        real_write = os.write
        monkeypatch.setattr(os, "write", lambda fd, data: (_ for _ in ()).throw(OSError(28, "No space left on device"))
                            if bytes(data[:4]) == b"\x89PNG" else real_write(fd, data))
    err = _err(capsys, args)
    assert len(err.splitlines()) == 1 and f"{tmp_path / 'P.png'}: " in err and ".partial" not in err, err
    _kept(tmp_path)


def test_the_summary_says_what_took_the_time(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SPACEGEN_CACHE", str(tmp_path / "fresh-cache"))
    t = np.linspace(0.0, 1.0, 101)
    write_motion(tmp_path / "m.csv", t, {"q1": q_of_t(t)})
    args = ["simulate", "two_link", "--motion", str(tmp_path / "m.csv"), "--out", str(tmp_path / "o.csv")]
    assert main(args) == 0
    first = capsys.readouterr().out
    assert main(args) == 0
    second = capsys.readouterr().out
    import re
    flight = re.search(r"1 s of flight, in ([\d.e-]+) s\n", first)
    built = re.search(r"before that, generating and compiling the C of two_link took ([\d.e-]+) s \(cached in "
                      + re.escape(str(tmp_path / "fresh-cache")) + r": later runs skip it\)", first)
    assert flight and built, first
    assert float(flight.group(1)) < float(built.group(1)), first
    assert "generating" not in second and "came from the cache" in second, second


def test_an_empty_cache_variable_counts_as_unset(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("SPACEGEN_CACHE", "")
    assert build.cache_dir() == tmp_path / "home" / ".cache" / "spacegen"


def _stderr_warnings(capsys, args):
    assert main(args) == 0
    return [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("spacegen: warning:")]


def test_plausible_input_gets_no_warning(tmp_path, capsys):
    t = np.linspace(0.0, 1.0, 101)
    write_motion(tmp_path / "m.csv", t, {"q1": q_of_t(t)})
    assert _stderr_warnings(capsys, ["simulate", "two_link", "--motion", str(tmp_path / "m.csv"), "--twist",
                                     "0,0.3,0.2,0,0,0", "--out", str(tmp_path / "o.csv")]) == []


def test_times_in_milliseconds_are_suspected_from_the_drift(tmp_path, capsys):
    t = np.linspace(0.0, 1.0, 101)
    write_motion(tmp_path / "m.csv", 1000 * t, {"q1": q_of_t(t)})
    warnings = _stderr_warnings(capsys, ["simulate", "two_link", "--motion", str(tmp_path / "m.csv"), "--twist",
                                         "0,0.25,0.15,0,0,0", "--out", str(tmp_path / "o.csv")])
    traj = np.loadtxt(tmp_path / "o.csv", delimiter=",", skiprows=1)
    h = traj[:, 22:25]
    drift = np.max(np.linalg.norm(h - h[0], axis=1)) / np.linalg.norm(h[0])
    assert drift > 0.1        # the flight is absurd (10 s steps): the check is on the drift the file shows
    assert len(warnings) == 1 and f"drifts by {drift:.3g} of |h(0)|" in warnings[0], warnings
    assert "are the times in" in warnings[0] and "(not milliseconds)" in warnings[0]


def test_irregular_sampling_is_warned_about(tmp_path, capsys):
    rng = np.random.default_rng(7)
    t = np.sort(np.r_[0.0, rng.uniform(0, 1, 60), 1.0])
    write_motion(tmp_path / "m.csv", t, {"q1": q_of_t(t)})
    d = np.diff(t)
    warnings = _stderr_warnings(capsys, ["simulate", "two_link", "--motion", str(tmp_path / "m.csv"),
                                         "--out", str(tmp_path / "o.csv")])
    expected = f"the samples are irregular (steps from {d.min():.3g} to {d.max():.3g} s"
    assert any(expected in w for w in warnings), warnings


@pytest.mark.slow
def test_columns_of_held_joints_are_ignored_with_one_warning(tmp_path, capsys):
    """A motion file written for the whole gymnast, on the gymnast with two free joints:
    one warning for the 27 held joints' 54 columns, and the flight is that of the
    file without them."""
    locked = tmp_path / "locked.toml"
    assert main(["lock", "gymnast", "--keep", "shoulder_l_abd,shoulder_r_abd", "-o", str(locked)]) == 0
    full = load_model("gymnast")
    t = np.linspace(0.0, 0.2, 21)
    cols = {}
    for k, c in enumerate(full.coordinates):
        cols[c] = 0.3 * np.sin((k + 1) * t) if c.startswith("shoulder_") and c.endswith("_abd") else 0 * t
        cols[c + "_d"] = np.gradient(cols[c], t)
    write_motion(tmp_path / "full.csv", t, cols)
    keep = ["t", "shoulder_l_abd", "shoulder_l_abd_d", "shoulder_r_abd", "shoulder_r_abd_d"]
    write_motion(tmp_path / "own.csv", t, cols, header=keep)
    capsys.readouterr()
    assert main(["simulate", str(locked), "--motion", str(tmp_path / "full.csv"), "--twist", "0,1,0,0,0,0",
                 "--out", str(tmp_path / "a.csv")]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("spacegen: generating")]
    assert len(err) == 1 and err[0].startswith(f"spacegen: warning: {tmp_path / 'full.csv'}: line 1: ignored 54"
                                               " columns for joints that model 'gymnast' does not have"), err
    assert main(["simulate", str(locked), "--motion", str(tmp_path / "own.csv"), "--twist", "0,1,0,0,0,0",
                 "--out", str(tmp_path / "b.csv")]) == 0
    assert "warning" not in capsys.readouterr().err
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()


def _motion_fix_num(tmp_path):
    """The motion of two_link the number checks use: q1 = 0.5 sin(3t) at t = 0, 0.01 .. 0.2."""
    t = np.round(np.linspace(0.0, 0.2, 21), 2)
    path = tmp_path / "m.csv"
    write_motion(path, t, {"q1": 0.5 * np.sin(3 * t)})
    return path


@pytest.mark.parametrize("text", ["0_1", "１.５", "١٢", "0x10"])
def test_motion_numbers_are_plain_ascii(tmp_path, capsys, text):
    """Python's float() reads 0_1 as 1.0 and Unicode digits as numbers; a motion file may not."""
    lines = _motion_fix_num(tmp_path).read_text().splitlines()
    lines[7] = f"{lines[7].split(',')[0]},{text}"
    path = _lines(tmp_path, "odd.csv", lines)
    err = _err(capsys, ["simulate", "two_link", "--motion", str(path), "--out", str(tmp_path / "o.csv")])
    assert err == f"spacegen: error: {path}: line 8, column q1: not a number: {text!r}"
    assert not (tmp_path / "o.csv").exists()


def test_number_options_are_plain_ascii(tmp_path, capsys):
    base = ["simulate", "two_link", "--motion", str(_motion_fix_num(tmp_path)), "--out", str(tmp_path / "o.csv")]
    assert "argument --dt: '0_01' is not a number" in _err(capsys, base + ["--dt", "0_01"])
    assert "argument --smooth: '٠' is not a number" in _err(capsys, base + ["--smooth", "٠"])
    assert "--twist: '0_1,0,0,0,0,0' is not a list of numbers (number 1: not a number: '0_1')" in _err(
        capsys, base + ["--twist", "0_1,0,0,0,0,0"])
    assert "(number 16: not a number: '１')" in _err(capsys, base + ["--pose", "1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,１"])
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize("sigma", ["1e300", "1e155", "4"])
def test_a_smoothing_sigma_beyond_half_a_turn_is_refused(tmp_path, capsys, sigma):
    """smooth ** 2 overflowed from about 1e155; a noise of q beyond pi rad says nothing."""
    base = ["simulate", "two_link", "--motion", str(_motion_fix_num(tmp_path)), "--out", str(tmp_path / "o.csv")]
    err = _err(capsys, base + ["--smooth", sigma])
    assert err.startswith("spacegen: error: --smooth must be from 0 to pi (3.14159), the noise standard"
                          f" deviation of q in rad (m for a prismatic joint), got {float(sigma)!r}"), err
    assert not (tmp_path / "o.csv").exists()
    from generator.simulate.motion import MAX_SMOOTH
    t = np.linspace(0, 1, 11)
    model = load_model("two_link")
    assert S.motion_from_arrays(model, t, np.sin(t)[:, None], smooth=MAX_SMOOTH).q.shape == (11, 1)
