"""Synthetic test-bed traces: the project's own rig with a chosen material plus sensor noise.

What the calibration is tested on (docs/model.md §16.4): a material whose constants are
known, a protocol, the study's sensor noise; the same CSV format a lab records
(:func:`sma_mujoco.calibrate.traces.write_trace`).  Traces are simulated at the rig's own
1 ms physics step, not at the fit's coarser one, so the fit also meets the step's error.
"""
from __future__ import annotations

import numpy as np

from sma_mujoco.calibrate.fit import Noise, simulate
from sma_mujoco.calibrate.traces import Trace
from sma_mujoco.constants import RIG_TIMESTEP_S
from sma_mujoco.testbed.rig import SAMPLE_HZ, RigConfig
from sma_mujoco.wire.materials import WireMaterial


def step_protocol(levels_a, on_s: float = 6.0, off_s: float = 6.0) -> np.ndarray:
    """Heating steps from cold: each current for ``on_s``, then ``off_s`` at 0 A (100 Hz samples)."""
    per = [np.r_[np.full(int(round(on_s * SAMPLE_HZ)), float(i)), np.zeros(int(round(off_s * SAMPLE_HZ)))]
           for i in levels_a]
    return np.concatenate([np.zeros(int(SAMPLE_HZ))] + per)


def staircase_protocol(levels_a, dwell_s: float = 4.0) -> np.ndarray:
    """Up and down a staircase of currents (minor loops of the hysteresis), then off."""
    levels = list(levels_a) + list(levels_a)[-2::-1] + [0.0]
    return np.concatenate([np.zeros(int(SAMPLE_HZ))] +
                          [np.full(int(round(dwell_s * SAMPLE_HZ)), float(i)) for i in levels])


def sine_protocol(mean_a: float, amplitude_a: float, period_s: float, duration_s: float) -> np.ndarray:
    """A sinusoidal current (the held-out protocol), from a 1 s cold start."""
    t = np.arange(int(round(duration_s * SAMPLE_HZ))) / SAMPLE_HZ
    return np.r_[np.zeros(int(SAMPLE_HZ)), mean_a + amplitude_a * np.sin(2 * np.pi * t / period_s)]


def synthetic_trace(material: WireMaterial, rig: RigConfig, current_a: np.ndarray, *, noise: Noise = Noise(),
                    seed: int = 0, channels=("temp_c", "voltage_v"), timestep_s: float = RIG_TIMESTEP_S,
                    path: str = "<synthetic>") -> Trace:
    """The rig's sensors under ``current_a`` (100 Hz samples) with ``material``, plus Gaussian noise
    (``noise``, seeded); ``channels``: the optional channels to record."""
    current_a = np.asarray(current_a, dtype=float)
    t = np.arange(current_a.size) / SAMPLE_HZ
    exact = Trace(path=path, t=t, current_a=current_a, strain=np.zeros_like(t))
    sim = simulate(material, rig, exact, timestep_s)
    rng = np.random.default_rng(seed)

    def noisy(ch):
        return sim[ch] + rng.normal(0.0, noise.sigma(ch), t.size)

    return Trace(path=path, t=t, current_a=current_a, strain=noisy("strain"),
                 **{ch: noisy(ch) for ch in channels})


def example_batch(base: WireMaterial) -> WireMaterial:
    """A wire batch unlike the preset, as the calibration tests perturb it: transformation
    temperatures shifted by 3–5 K, convection +15 %, transformation strain −8 %, heat capacity
    +10 %, resistivities +8 / +6 %, heating tail +3 points."""
    return base.replace(name=f"{base.name}-example-batch", as_c=base.as_c + 5, af_c=base.af_c + 4,
                        ms_c=base.ms_c - 4, mf_c=base.mf_c - 3, h_offset_w_m2k=base.h_offset_w_m2k * 1.15,
                        transformation_strain=base.transformation_strain * 0.92,
                        cp_martensite_j_kgk=base.cp_martensite_j_kgk * 1.1,
                        cp_austenite_j_kgk=base.cp_austenite_j_kgk * 1.1,
                        resistivity_martensite_ohm_m=base.resistivity_martensite_ohm_m * 1.08,
                        resistivity_austenite_ohm_m=base.resistivity_austenite_ohm_m * 1.06,
                        tail_fraction=base.tail_fraction + 0.03)


def example_protocols(max_current_a: float) -> dict[str, np.ndarray]:
    """≈ 2 min to fit (heating steps from cold; a staircase up and down, whose minor loops show the
    hysteresis) and a held-out sinusoid (40 s), in fractions of I_max (0.4 A for 150 µm)."""
    i = max_current_a
    return {"steps": step_protocol([0.5 * i, 0.65 * i, 0.8 * i, i]),
            "stairs": staircase_protocol([0.375 * i, 0.5 * i, 0.625 * i, 0.75 * i, 0.875 * i, i]),
            "sine": sine_protocol(0.675 * i, 0.25 * i, 10.0, 40.0)}
