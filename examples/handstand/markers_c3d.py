"""Make markers.c3d, a motion-capture-like trial of the handstand whose truth is known.

The truth is tracking-truth.csv (the free handstand's optimum at alpha = 0.05, N = 10, at 100 Hz;
see tracking_record.py). Nine markers are put on the gymnast's joints and toes by the model's
forward kinematics and written as a C3D file with ezc3d, the way a lab would record them:

* in millimetres, at 100 Hz, over a trial of 1.5 s: the gymnast still for START s, the movement
  (the problem's window [START, START + 1]), still again;
* in the lab's axes: the gymnast moves in its y-z plane, facing -y (the model's x is the lab's -y,
  the hands at lab y = 1.5 m), z up; the lab's x (across the plane) is 0.12 m, with noise;
* with NOISE_MM of Gaussian noise on every coordinate (NumPy seed SEED);
* with gaps: TOE_U lost by the cameras for 0.1 s (residual -1), ANK_L NaN for 0.05 s.

Run from anywhere:

    python examples/handstand/markers_c3d.py
"""
from pathlib import Path

import numpy as np
from tracking_record import truth  # beside this file: a script's folder is on its path

import ocframe

HERE = Path(__file__).resolve().parent
RATE_HZ, START, TRIAL_S = 100.0, 0.25, 1.5
NOISE_MM, SEED = 1.0, 0
HANDS_Y = 1.5  # the wrist's lab y (m): the problem's offset is [-HANDS_Y, 0]
#: marker label -> model point (markers.toml's table)
MARKERS = {"ELB": "distal:forearm", "SHO": "distal:arm", "HIP": "distal:trunk",
           "KNE_L": "distal:thigh_l", "ANK_L": "distal:shin_l", "TOE_L": "A6",
           "KNE_U": "distal:thigh_u", "ANK_U": "distal:shin_u", "TOE_U": "A9"}
LOST = {"TOE_U": (0.55, 0.65)}  # lab seconds, residual -1
NAN = {"ANK_L": (0.90, 0.95)}   # lab seconds, NaN coordinates


def trial(movement):
    """(times, labels, positions (frames, markers, 3) in mm, lost (frames, markers)) of the trial."""
    model = ocframe.load_model(HERE / "gymnast.toml")
    times = np.arange(int(round(TRIAL_S * RATE_HZ)) + 1) / RATE_HZ
    q = np.asarray(movement.trajectory(np.clip(times - START, 0.0, movement.duration))["q"])
    plane = np.stack([model.point(p, q) for p in MARKERS.values()], axis=1)  # (frames, markers, 2)
    rng = np.random.default_rng(SEED)
    lab = np.empty(plane.shape[:2] + (3,))
    lab[..., 0] = 0.12
    lab[..., 1] = HANDS_Y - plane[..., 0]
    lab[..., 2] = plane[..., 1]
    lab = lab * 1000.0 + rng.normal(0.0, NOISE_MM, lab.shape)
    labels = list(MARKERS)
    lost = np.zeros(lab.shape[:2], bool)
    for gaps, flag in ((LOST, lost), (NAN, None)):
        for label, (a, b) in gaps.items():
            frames = (times >= a - 1e-9) & (times <= b + 1e-9)
            if flag is None:
                lab[frames, labels.index(label)] = np.nan
            else:
                flag[frames, labels.index(label)] = True
    return times, labels, lab, lost


def write(path, times, labels, lab, lost):
    import ezc3d

    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [RATE_HZ]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d.add_parameter("POINT", "UNITS", "mm")
    pts = np.ones((4, len(labels), len(times)))
    pts[:3] = np.transpose(lab, (2, 1, 0))
    c3d["data"]["points"] = pts
    c3d["data"]["meta_points"]["residuals"] = np.where(lost.T, -1.0, 0.0)[None]
    c3d.write(str(path))


if __name__ == "__main__":
    out = HERE / "markers.c3d"
    times, labels, lab, lost = trial(truth())
    write(out, times, labels, lab, lost)
    print(f"{out}: {len(labels)} markers, {len(times)} frames at {RATE_HZ:g} Hz (mm), noise sd {NOISE_MM} mm, "
          f"{int(lost.sum())} samples lost and {int(np.isnan(lab[..., 0]).sum())} NaN")
