"""Several points of a rigid body per pose, a 6-D pose, and per-pose uncertainty: what they give the
fit, read and written by the measurement CSV, checked on twins made to show each."""
import json

import numpy as np
import pytest

import elmcal
from elmcal import InputError
from elmcal import calibration as C
from elmcal.calibration import evaluation as E
from elmcal.data import measurements as M
from elmcal.data import rigid_body as RB
from elmcal.twin import Twin
from conftest import run_cli

# The markers of one body on the flange [m] (point 1 first), as a motion-capture body gives them.
MARKERS = np.array([[0.0, 0.0, 0.1], [0.08, 0.0, 0.12], [0.0, 0.08, 0.12], [-0.06, -0.05, 0.1]])
GEOMETRY = {"shoulder_lift_joint": {"length_mm": 0.8, "zero_offset_deg": 0.05},
            "elbow_joint": {"length_mm": -0.6, "origin_rpy_deg": [0.03, 0, 0.02]},
            "wrist_1_joint": {"zero_offset_deg": -0.08},
            "wrist_2_joint": {"zero_offset_deg": 0.06, "origin_rpy_deg": [0, 0.04, 0]},
            "wrist_3_joint": {"origin_rpy_deg": [0.05, 0, 0]}}


@pytest.fixture(scope="module")
def ur10():
    return elmcal.load_robot("ur10")


def configurations(n, rng):
    return np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-2.2, -0.9, n), rng.uniform(0.6, 2.2, n),
                            rng.uniform(-np.pi, np.pi, (n, 3))])


def tracker():
    T = np.eye(4)
    T[:3, :3] = elmcal.rpy_to_matrix(0.1, -0.2, 1.0)
    T[:3, 3] = [2.0, -1.0, 0.3]
    return T


def measure(real, Q, rng, noise_mm, R_body=np.eye(3)):
    """The markers (N, 4, 3) [mm] and the body's orientation (N, 3, 3) in the tracker frame."""
    F, T = real.fk_chain(Q), tracker()
    P = np.einsum("nij,kj->nki", F[:, :3, :3], MARKERS) + F[:, None, :3, 3]
    P = (P @ T[:3, :3].T + T[:3, 3]) * 1000.0
    return P + rng.normal(0, noise_mm, P.shape), T[:3, :3] @ F[:, :3, :3] @ R_body


def held_out_error(cal, real, Q, rng):
    P, _ = measure(real, Q, rng, 0.0)
    return float(np.linalg.norm(P[:, 0] - C.predict_mm(cal, Q), axis=1).mean())


def test_four_points_of_a_body_lower_the_error_of_point_1(ur10):
    """The same 40 poses measured as 4 markers: calibrating on all 4 lowers the held-out error of point
    1 against point 1 alone, each marker's offset found without a start; the per-point errors named."""
    rng = np.random.default_rng(3)
    real = Twin(ur10, {"geometry": GEOMETRY}).real
    Q, Qe = configurations(40, rng), configurations(300, rng)
    P, _ = measure(real, Q, rng, 0.1)
    one, _ = C.calibrate_mm(ur10, Q, P[:, 0], kinds=("nominal", "kinematic"))
    four, rep = C.calibrate_mm(ur10, Q, P.reshape(len(Q), -1), kinds=("nominal", "kinematic"))
    e1, e4 = held_out_error(one, real, Qe, rng), held_out_error(four, real, Qe, rng)
    assert rep["chosen"] == "kinematic"
    assert e4 < 0.75 * e1, (e1, e4)
    found = np.vstack([np.asarray(four.T_tip_tool)[:3, 3], np.asarray(four.other_points)])
    assert np.abs(found - MARKERS).max() < 2e-3  # each marker within 2 mm (the chain's errors absorb the rest)
    # evaluate: the error of each point beside point 1's
    Pe, _ = measure(real, Qe, rng, 0.0)
    data = {"joints": Qe, "joint_units": ["deg"] * 6, "measured_mm": Pe[:, 0], "other_points_mm": Pe[:, 1:],
            "measured_frame": "tracker"}
    res = E.evaluate_any(four, data, "twin")
    assert [p["point"] for p in res["points"]] == [2, 3, 4]
    assert abs(res["after"]["mean_mm"] - e4) < 1e-9
    assert all(p["mean_mm"] < 3 * e4 for p in res["points"])


def test_an_orientation_is_three_points_and_evaluate_reports_its_error(ur10, tmp_path):
    """A 6-D measurement (0.1 mm, 0.002 deg) through the CSV (its Euler convention named): calibrate
    fits the orientation where its own CV says it pays, which lowers the held-out error of the point;
    the body's orientation on the tool recovered; evaluate and the report give the orientation error."""
    rng = np.random.default_rng(5)
    real = Twin(ur10, {"geometry": GEOMETRY}).real
    R_body = elmcal.rpy_to_matrix(0.3, -0.1, 0.7)
    Q, Qe = configurations(80, rng), configurations(300, rng)
    P, R = measure(real, Q, rng, 0.1, R_body)
    R_noisy = np.array([r @ elmcal.rpy_to_matrix(*rng.normal(0, np.radians(0.002), 3)) for r in R])
    angles = _euler_xyz_deg(R_noisy)
    assert np.abs(RB.euler_matrices(angles, "XYZ") - R_noisy).max() < 1e-9
    M.write(tmp_path / "m.csv", joints=Q, measured_mm=P[:, 0], measured_orientation_deg=angles,
            orientation_convention="XYZ", comments=["measured_frame: tracker"])
    data = M.read(tmp_path / "m.csv")
    assert data["orientation_convention"] == "XYZ"
    np.testing.assert_allclose(data["measured_orientation_deg"], angles, atol=1e-6)
    fit = RB.fit_inputs(data, True, 0.1, 0.002)
    assert fit["points_mm"].shape == (80, 12) and fit["lever_mm"] == pytest.approx(0.1 / np.radians(0.002))
    assert RB.fit_inputs(data)["lever_mm"] == pytest.approx(RB.DEFAULT_POINT_STD_MM / np.radians(RB.DEFAULT_ORIENTATION_STD_DEG))
    cal, rep = C.calibrate_mm(ur10, Q, fit["points_mm"], kinds=("nominal", "kinematic"))
    plain, _ = C.calibrate_mm(ur10, Q, P[:, 0], kinds=("nominal", "kinematic"))
    assert held_out_error(cal, real, Qe, rng) < 0.9 * held_out_error(plain, real, Qe, rng)
    R_tool = RB.tool_rotation(np.asarray(cal.T_tip_tool)[:3, 3], cal.other_points)
    assert R_tool is not None and RB.angle_deg(R_tool[None], R_body[None])[0] < 0.01
    res = E.evaluate_any(cal, data, "twin")
    assert res["orientation"]["mean_deg"] < 0.01 and res["orientation"]["tool_orientation_from"] == "the calibration"
    out = run_cli("evaluate", _saved(cal, tmp_path), tmp_path / "m.csv")
    assert "orientation" in out.stdout and " deg " in out.stdout
    # calibrate decides on the orientation and says so in the file; the report shows the orientation error
    out = run_cli("calibrate", tmp_path / "m.csv", "--robot", "ur10", "-o", tmp_path / "c.json", "--json", "--quiet",
                  "--candidates", "nominal,kinematic", "--report", tmp_path / "R", "--point-std-mm", "0.1",
                  "--orientation-std-deg", "0.002")
    assert out.returncode == 0, out.stderr
    rep = json.loads(out.stdout)
    assert rep["orientation"]["used"] is True
    assert rep["orientation"]["kinematic_cv_with_mm"] < 0.995 * rep["orientation"]["kinematic_cv_without_mm"]
    stored = C.report_of(elmcal.core.Calibration.load(str(tmp_path / "c.json")))
    assert stored["points_per_pose"] == 4 and "the orientation (XYZ Euler" in stored["measurements"]
    html = (tmp_path / "R" / "report.html").read_text()
    assert 'id="row-orientation"' in html and 'id="row-measurements"' in html


def _saved(cal, tmp_path):
    cal.save(str(tmp_path / "cal.json"))
    back = elmcal.core.Calibration.load(str(tmp_path / "cal.json"))
    np.testing.assert_allclose(np.asarray(back.other_points), np.asarray(cal.other_points), atol=1e-12)
    return tmp_path / "cal.json"


def _euler_xyz_deg(R):
    """Intrinsic XYZ angles of rotations R (R = Rx(a) Ry(b) Rz(c)), |b| < 90 deg."""
    b = np.arcsin(np.clip(R[:, 0, 2], -1, 1))
    a = np.arctan2(-R[:, 1, 2], R[:, 2, 2])
    c = np.arctan2(-R[:, 0, 1], R[:, 0, 0])
    return np.degrees(np.column_stack([a, b, c]))


def test_per_pose_uncertainty_weighs_the_fit(ur10):
    """Half the poses measured 10x noisier, the file saying so: the weighted kinematic fit's held-out
    error is lower than the unweighted one's on the same poses."""
    rng = np.random.default_rng(11)
    real = Twin(ur10, {"geometry": GEOMETRY}).real
    Q, Qe = configurations(80, rng), configurations(300, rng)
    std = np.where(np.arange(80) % 2 == 0, 0.02, 0.5)
    P, _ = measure(real, Q, rng, 0.0)
    P1 = P[:, 0] + rng.normal(0, 1, (80, 3)) * std[:, None]
    plain, _ = C.calibrate_mm(ur10, Q, P1, kinds=("nominal", "kinematic"))
    weighted, _ = C.calibrate_mm(ur10, Q, P1, kinds=("nominal", "kinematic"), pose_std_mm=std)
    ep, ew = held_out_error(plain, real, Qe, rng), held_out_error(weighted, real, Qe, rng)
    assert ew < 0.6 * ep, (ep, ew)


@pytest.mark.parametrize("header, rows, words", [
    ("pose,j1_deg,mx_mm,my_mm,mz_mm,m2x_mm,m2y_mm", ["1,0,1,2,3,4,5"], "point 2 needs m2x_mm, m2y_mm and m2z_mm"),
    ("pose,j1_deg,mx_mm,my_mm,mz_mm,m3x_mm,m3y_mm,m3z_mm", ["1,0,1,2,3,4,5,6"], "without gaps"),
    ("pose,j1_deg,m2x_mm,m2y_mm,m2z_mm", ["1,0,4,5,6"], "need point 1"),
    ("pose,j1_deg,mx_mm,my_mm,mz_mm,mrx_deg,mry_deg,mrz_deg", ["1,0,1,2,3,4,5,6"], "needs its Euler convention"),
    ("pose,j1_deg,mx_mm,my_mm,mz_mm,std_mm", ["1,0,1,2,3,0"], "must be > 0"),
    ("pose,j1_deg,mx_mm,my_mm,mz_mm,std_mm", ["1,0,1,2,3,5000"], "at most 1000 mm"),
    ("# measured_orientation: XYZ\npose,j1_deg,mx_mm,my_mm,mz_mm,mrx_deg,mry_deg,mrz_deg,std_deg", ["1,0,1,2,3,4,5,6,45"],
     "at most 10 deg"),
    ("pose,j1_deg,mx_mm,my_mm,mz_mm," + ",".join(f"m{k}{a}_mm" for k in range(2, 64) for a in "xyz"),
     ["1,0,1,2,3," + ",".join(["1"] * 186)], "at most 61 points"),
    ("pose,j1_deg,mx_mm,my_mm,mz_mm,std_mm,std_x_mm,std_y_mm,std_z_mm", ["1,0,1,2,3,1,1,1,1"], "not both"),
    ("pose,j1_deg,mx_mm,my_mm,mz_mm,std_deg", ["1,0,1,2,3,0.1"], "without a measured orientation"),
])
def test_bad_body_columns_are_named(tmp_path, header, rows, words):
    f = tmp_path / "bad.csv"
    f.write_text("\n".join([header] + rows) + "\n")
    with pytest.raises(InputError, match=words):
        M.read(f)


def test_an_unknown_convention_is_named(tmp_path):
    f = tmp_path / "bad.csv"
    f.write_text("# measured_orientation: QQQ\npose,j1_deg,mx_mm,my_mm,mz_mm,mrx_deg,mry_deg,mrz_deg\n1,0,1,2,3,4,5,6\n")
    with pytest.raises(InputError, match="found 'QQQ'"):
        M.read(f)


def test_the_core_names_mismatched_points_and_uncertainties(ur10):
    rng = np.random.default_rng(1)
    Q = configurations(20, rng)
    with pytest.raises(InputError, match="N x 3K"):
        elmcal.core.calibrate(ur10, Q, np.zeros((20, 4)), elmcal.core.CalibrateOptions())
    o = elmcal.core.CalibrateOptions()
    o.pose_std_m = np.ones(7)
    with pytest.raises(InputError, match="7 standard deviations for 20 poses"):
        elmcal.core.calibrate(ur10, Q, np.zeros((20, 3)), o)


def test_convert_columns_keeps_points_orientation_and_uncertainty(tmp_path):
    """convert --from csv maps the body's other points, its orientation (the convention named) and the
    per-axis standard deviations; the written file reads back with each (std as the axes' RMS)."""
    src = tmp_path / "theirs.csv"
    src.write_text("id;q1;x;y;z;x2;y2;z2;a;b;c;sx;sy;sz\n"
                   "p1;10;100;200;300;110;200;300;1;2;3;0,01;0,02;0,02\n"
                   "p2;20;101;201;301;111;201;301;4;5;6;0,02;0,02;0,02\n")
    spec = ("pose=id,j1_deg=q1,mx_mm=x,my_mm=y,mz_mm=z,m2x_mm=x2,m2y_mm=y2,m2z_mm=z2,mrx_deg=a,mry_deg=b,mrz_deg=c,"
            "std_x_mm=sx,std_y_mm=sy,std_z_mm=sz")
    out = run_cli("convert", "--from", "csv", src, "-o", tmp_path / "m.csv", "--columns", spec)
    assert out.returncode == 2 and "--orientation-convention" in out.stderr
    out = run_cli("convert", "--from", "csv", src, "-o", tmp_path / "m.csv", "--columns", spec,
                  "--orientation-convention", "xyz")
    assert out.returncode == 0, out.stderr
    d = M.read(tmp_path / "m.csv")
    np.testing.assert_allclose(d["other_points_mm"][:, 0], [[110, 200, 300], [111, 201, 301]])
    np.testing.assert_allclose(d["measured_orientation_deg"], [[1, 2, 3], [4, 5, 6]])
    assert d["orientation_convention"] == "xyz"
    np.testing.assert_allclose(d["std_mm"], [np.sqrt((0.01 ** 2 + 2 * 0.02 ** 2) / 3), 0.02], atol=1e-6)


def test_the_screening_counts_in_stated_standard_deviations(ur10):
    """Two poses 15 mm off: the one the file says is 0.05 mm certain is a gross outlier; the one it
    says is 20 mm uncertain is not (its miss is within its own uncertainty), and without the stated
    uncertainties both are dropped."""
    from elmcal.data import plausibility

    rng = np.random.default_rng(2)
    real = Twin(ur10, {"geometry": GEOMETRY}).real
    Q = configurations(60, rng)
    P, _ = measure(real, Q, rng, 0.05)
    P1 = P[:, 0].copy()
    P1[[10, 20]] += [15.0, 0.0, 0.0]
    std = np.full(60, 0.05)
    std[20] = 20.0
    keep, notes = plausibility.screen_registration(ur10, Q, P1, (0, 0, 0), "twin", std_mm=std)
    assert not keep[10] and keep[20] and keep.sum() == 59 and "pose 11" in notes[0]
    keep, _ = plausibility.screen_registration(ur10, Q, P1, (0, 0, 0), "twin")
    assert not keep[10] and not keep[20]


def test_convert_refuses_what_its_reader_would(tmp_path):
    """A stated standard deviation of 0 is refused by convert, not written for calibrate to refuse."""
    src = tmp_path / "theirs.csv"
    src.write_text("q1,x,y,z,s\n10,100,200,300,0\n20,101,201,301,0.01\n")
    out = run_cli("convert", "--from", "csv", src, "-o", tmp_path / "m.csv", "--columns",
                  "j1_deg=q1,mx_mm=x,my_mm=y,mz_mm=z,std_mm=s")
    assert out.returncode == 2 and "std_mm: a standard deviation must be > 0" in out.stderr, out.stderr
    assert not (tmp_path / "m.csv").exists()


def test_ipa_files_keep_the_probes_orientation_and_b_its_deviations(ipa_series, ur10):
    """convert --from ipa keeps the T-Mac's orientation (intrinsic XYZ) and Series B's standard
    deviations; the convention is the one under which the measured rotation between poses is the
    nominal robot's (other conventions are off by degrees)."""
    _, files = ipa_series
    a, b = M.read(files["A"]), M.read(files["B"])
    assert a["orientation_convention"] == b["orientation_convention"] == "XYZ"
    assert "std_mm" not in a and b["std_mm"].shape == (len(b["pose"]),) and 0 < np.median(b["std_mm"]) < 0.1
    assert 0 < np.median(b["std_deg"]) < 0.01
    rows = np.arange(0, len(a["pose"]), 50)
    F = ur10.fk_chain(a["joints"][rows])[:, :3, :3]

    def mismatch(conv):
        R = RB.euler_matrices(a["measured_orientation_deg"][rows], conv)
        return np.mean(np.abs(RB.angle_deg(R[:-1], R[1:]) - RB.angle_deg(F[:-1], F[1:])))

    assert mismatch("XYZ") < 0.1 and mismatch("xyz") > 1.0 and mismatch("ZYZ") > 1.0


def test_a_quaternion_is_an_orientation_too(ur10, tmp_path):
    """A motion-capture rigid body's quaternion (mqw..): the same rotations as its Euler angles, the
    same fit; its norm checked, one orientation per file; convert --columns maps it."""
    rng = np.random.default_rng(9)
    R = np.array([elmcal.rpy_to_matrix(*rng.uniform(-np.pi, np.pi, 3)) for _ in range(20)])
    # w, x, y, z of R (Shepperd's method is not needed for a check: from the matrix's trace, w > 0 rows only)
    w = np.sqrt(np.maximum(1e-12, 1 + np.trace(R, axis1=1, axis2=2))) / 2
    q = np.column_stack([w, (R[:, 2, 1] - R[:, 1, 2]) / (4 * w), (R[:, 0, 2] - R[:, 2, 0]) / (4 * w),
                         (R[:, 1, 0] - R[:, 0, 1]) / (4 * w)])
    ok = w > 0.2
    np.testing.assert_allclose(RB.quaternion_matrices(q[ok]), R[ok], atol=1e-9)
    np.testing.assert_allclose(RB.quaternion_matrices(-q[ok]), R[ok], atol=1e-9)  # q and -q: one rotation
    P = rng.uniform(500, 1500, (20, 3))
    M.write(tmp_path / "q.csv", joints=np.zeros((20, 6)), measured_mm=P, measured_quaternion=q * 1.004)
    d = M.read(tmp_path / "q.csv")
    np.testing.assert_allclose(RB.measured_rotations(d), RB.quaternion_matrices(q), atol=1e-5)  # 6 decimals written
    assert "quaternion" in RB.fit_inputs(d)["used"][1]
    bad = tmp_path / "bad.csv"
    bad.write_text("pose,j1_deg,mx_mm,my_mm,mz_mm,mqw,mqx,mqy,mqz\n1,0,1000,2,3,0.5,0.5,0.5,0.2\n")
    with pytest.raises(InputError, match="norm 0.8888"):
        M.read(bad)
    bad.write_text("# measured_orientation: XYZ\npose,j1_deg,mx_mm,my_mm,mz_mm,mqw,mqx,mqy,mqz,mrx_deg,mry_deg,mrz_deg\n"
                   "1,0,1000,2,3,1,0,0,0,0,0,0\n")
    with pytest.raises(InputError, match="not both"):
        M.read(bad)
    src = tmp_path / "mocap.csv"
    src.write_text("frame,q1,X,Y,Z,QW,QX,QY,QZ\nF1,10,1.1,0.2,0.3,1,0,0,0\nF2,20,1.2,0.3,0.4,0,1,0,0\n")
    out = run_cli("convert", "--from", "csv", src, "-o", tmp_path / "m.csv", "--columns",
                  "pose=frame,j1_deg=q1,mx_mm=X:m,my_mm=Y:m,mz_mm=Z:m,mqw=QW,mqx=QX,mqy=QY,mqz=QZ")
    assert out.returncode == 0, out.stderr
    np.testing.assert_allclose(M.read(tmp_path / "m.csv")["measured_quaternion"], [[1, 0, 0, 0], [0, 1, 0, 0]])


def test_evaluate_tells_the_markers_from_the_orientations_points(ur10):
    """A calibration of markers and an orientation keeps both among its other points (the orientation's
    three last): evaluate compares the file's markers with the markers, never with those three, and a
    file with more markers than the calibration knows gets no per-point errors."""
    rng = np.random.default_rng(21)
    real = Twin(ur10, {"geometry": GEOMETRY}).real
    Q = configurations(60, rng)
    P, R = measure(real, Q, rng, 0.02)
    data = {"joints": Q, "joint_units": ["deg"] * 6, "measured_mm": P[:, 0], "other_points_mm": P[:, 1:2],
            "measured_quaternion": _quaternions(R), "measured_frame": "tracker"}
    fit = RB.fit_inputs(data, True, 0.02, 0.002)
    assert fit["points_mm"].shape == (60, 3 * 5)  # point 1, one marker, the orientation's three
    cal, _ = C.calibrate_mm(ur10, Q, fit["points_mm"], kinds=("nominal", "kinematic"))
    assert len(cal.other_points) == 4
    res = E.evaluate_any(cal, data, "twin")
    assert [p["point"] for p in res["points"]] == [2] and res["points"][0]["mean_mm"] < 0.1
    res = E.evaluate_any(cal, dict(data, other_points_mm=P[:, 1:]), "twin")  # 3 markers: the calibration knows 1
    assert "points" not in res and res["orientation"]["mean_deg"] < 0.01


def _quaternions(R):
    """w, x, y, z of rotations R (N, 3, 3), through the largest of the four (any rotation)."""
    out = []
    for r in R:
        t = np.trace(r)
        if t > 0:
            s = 2 * np.sqrt(1 + t)
            out.append([s / 4, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s])
        else:
            i = int(np.argmax(np.diag(r)))
            j, k = (i + 1) % 3, (i + 2) % 3
            s = 2 * np.sqrt(1 + r[i, i] - r[j, j] - r[k, k])
            q = np.zeros(4)
            q[0] = (r[k, j] - r[j, k]) / s
            q[1 + i], q[1 + j], q[1 + k] = s / 4, (r[j, i] + r[i, j]) / s, (r[k, i] + r[i, k]) / s
            out.append(q)
    q = np.array(out)
    assert np.abs(RB.quaternion_matrices(q) - R).max() < 1e-9
    return q
