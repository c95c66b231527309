"""Reader of the ISB 2-D inverse-dynamics benchmark (van den Bogert & de Koning 1996).

A forward simulation of running (thigh, shank, foot; x forward, y up) at 10 kHz, 6001 samples,
heel strike at sample 3001 (1-based), with exactly known joint moments (CCW positive, acting on
the distal segment at its proximal joint) and joint-force magnitudes. Files (whitespace, no
header): all.kin (hip, knee, ankle, toe x, y; m), all.frc (GRF Fx, Fy on the foot, N; COP x, m;
COP y = 0), all.mom (hip, knee, ankle moment, N m), all.fmg (hip, knee, ankle |F|, N).

References:
    A. J. van den Bogert, J. J. de Koning, "On optimal filtering for inverse dynamics analysis",
        Proc. 9th Canadian Society for Biomechanics Congress, 1996, pp. 214-215;
        https://isbweb.org/data/invdyn/ (inertial parameters below are from that page).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from jaxkin.io._text import load_numeric

__all__ = ["ISBBenchmark", "ISB_SEGMENTS", "ISB_RATE_HZ", "ISB_HEEL_STRIKE", "read_isb_benchmark"]

ISB_RATE_HZ = 10000.0
ISB_HEEL_STRIKE = 3000  # 0-based index of sample 3001 (heel strike)

# segment: (mass kg, inertia about the COM kg m^2, COM distance from the proximal joint as a
# fraction of the segment length); the ISB benchmark page (PROVENANCE.md of the data folder)
ISB_SEGMENTS = {
    "thigh": {"mass_kg": 6.85, "inertia_kgm2": 0.145361267, "com_fraction": 0.4323725},
    "shank": {"mass_kg": 2.86, "inertia_kgm2": 0.042996389, "com_fraction": 0.4334975},
    "foot": {"mass_kg": 1.00, "inertia_kgm2": 0.0200, "com_fraction": 0.0},
}


@dataclasses.dataclass(frozen=True)
class ISBBenchmark:
    """The benchmark record (all arrays have T = 6001 rows; x forward, y up).

    Attributes:
        time_s: (T,) s, 0 at the first sample.
        hip_m, knee_m, ankle_m, toe_m: (T, 2) joint-centre (and toe) positions, m.
        grf_N: (T, 2) ground reaction force on the foot (Fx, Fy), N.
        cop_m: (T, 2) centre of pressure (x, y = 0), m.
        moment_Nm: (T, 3) true hip, knee, ankle moments, N m, CCW positive, on the distal segment.
        force_magnitude_N: (T, 3) true hip, knee, ankle joint-force magnitudes, N.
        rate_hz: 10000.
        heel_strike: 0-based index of heel strike (3000).
        segments: inertial parameters (ISB_SEGMENTS).
        units: field -> unit.
    """

    time_s: np.ndarray
    hip_m: np.ndarray
    knee_m: np.ndarray
    ankle_m: np.ndarray
    toe_m: np.ndarray
    grf_N: np.ndarray
    cop_m: np.ndarray
    moment_Nm: np.ndarray
    force_magnitude_N: np.ndarray
    rate_hz: float = ISB_RATE_HZ
    heel_strike: int = ISB_HEEL_STRIKE
    segments: dict = dataclasses.field(default_factory=lambda: dict(ISB_SEGMENTS))
    units: dict = dataclasses.field(
        default_factory=lambda: {
            "time_s": "s",
            "hip_m": "m",
            "knee_m": "m",
            "ankle_m": "m",
            "toe_m": "m",
            "grf_N": "N",
            "cop_m": "m",
            "moment_Nm": "N m",
            "force_magnitude_N": "N",
        }
    )

    @property
    def n_samples(self) -> int:
        return int(self.time_s.shape[0])


def read_isb_benchmark(folder=None) -> ISBBenchmark:
    """Read all.kin, all.frc, all.mom and all.fmg from ``folder``.

    Args:
        folder: the benchmark folder (default: the external data's
            ``isb_invdyn_benchmark_vandenbogert``).

    Returns:
        ISBBenchmark.

    Raises:
        FileNotFoundError: a file is missing.
        ValueError: a file has the wrong number of columns, non-numeric entries, or the files
            differ in length.
    """
    if folder is None:
        from jaxkin.data_paths import external_dir

        folder = external_dir("isb_invdyn_benchmark_vandenbogert")
    folder = Path(folder)
    kin = load_numeric(folder / "all.kin", ncols=8)
    frc = load_numeric(folder / "all.frc", ncols=3)
    mom = load_numeric(folder / "all.mom", ncols=3)
    fmg = load_numeric(folder / "all.fmg", ncols=3)
    lengths = {"all.kin": len(kin), "all.frc": len(frc), "all.mom": len(mom), "all.fmg": len(fmg)}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"{folder}: the benchmark files differ in length: {lengths}")
    if not np.all(np.isfinite(kin)):
        raise ValueError(f"{folder / 'all.kin'}: non-finite marker coordinates")
    n = len(kin)
    cop = np.stack([frc[:, 2], np.zeros(n)], axis=1)
    return ISBBenchmark(
        time_s=np.arange(n) / ISB_RATE_HZ,
        hip_m=kin[:, 0:2],
        knee_m=kin[:, 2:4],
        ankle_m=kin[:, 4:6],
        toe_m=kin[:, 6:8],
        grf_N=frc[:, 0:2],
        cop_m=cop,
        moment_Nm=mom,
        force_magnitude_N=fmg,
    )
