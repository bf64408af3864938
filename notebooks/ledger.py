"""The reproduction ledger: every quantitative claim of the two seeds beside ours.

``python notebooks/ledger.py`` renders ``docs/reproduction.md`` from the rows below
(where each seed states a number, and its value) and from the claims the notebooks
write when they run (``notebooks/figures/*.claims.json``: our value, where it was
computed, the verdict).  ``tests/test_reproduction.py`` fails when the page is
stale; ``tests/test_notebooks.py`` fails when a notebook's claims differ from the
committed JSON.  Seeds: the thesis chapter [Thesis] and the wheelchair paper
[Khooban2012] (docs/references.md).
"""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
PAGE = HERE.parent / "docs" / "reproduction.md"

T, W = "thesis", "wheelchair"
DCO, RSMO, WCH = "dc_motor_observers.ipynb", "dc_motor_robust_smo.ipynb", "wheelchair_smo.ipynb"
DESIGN_DC, DESIGN_W = "design/dc_motor.toml", "design/wheelchair.toml"

#: (key, seed, where the seed states it, the seed's value, ours, where ours is, verdict);
#: ours / where / verdict are replaced by a notebook's claim of the same key.
ROWS = [
    ("thesis.Ra", T, "Table 4.1", "Ra = 1.52 (unit lost)", "1.52 Ω", DESIGN_DC, "matches (input)"),
    ("thesis.La", T, "Table 4.1", "La = 6.82e-3 H", "6.82e-3 H", DESIGN_DC, "matches (input)"),
    ("thesis.Psi", T, "Table 4.1", "Ψ = 0.33 Wb", "0.33 Wb", DESIGN_DC, "matches (input)"),
    ("thesis.J", T, "Table 4.1", "J = 0.0192 kg m²", "0.0192 kg m²", DESIGN_DC, "matches (input)"),
    ("thesis.MFl", T, "Table 4.1", "MFl = 0.36e-3 N m s", "0.36e-3 N m s", DESIGN_DC, "matches (input)"),
    ("thesis.ML", T, "§4.2", "load torque fixed at 0.1 (unit lost)", "0.1 N m", DESIGN_DC, "matches (input)"),
    ("thesis.order", T, "§4.2", "second-order model, inputs VA and ML, outputs IA and ω", "n = 2; input VA, "
     "unknown input ML, outputs IA, ω", DESIGN_DC, "matches (input)"),
    ("thesis.VA", T, "§4.2", "armature voltage a step (size not given)", "0 → 12 V at t = 0", DCO,
     "not stated in the seed"),
    ("thesis.T", T, "Eqs 4.5–4.6", "sampling time T (value not given)", "1 ms", DESIGN_DC,
     "not stated in the seed"),
    ("thesis.poles", T, "§4.4 (implied by Table 4.1)", "—", "", DCO, ""),
    ("thesis.observability", T, "§4.4", "both states observable (rank n = 2)", "rank 2 (C = I)", DCO,
     "matches"),
    ("thesis.speedup_range", T, "§4.3.1", "observer 5 to 10 times faster than the plant", "10 ×", DESIGN_DC,
     "matches (input)"),
    ("thesis.lo_poles", T, "§4.4", "LO poles 10 × the system poles", "", DCO, ""),
    ("thesis.uio_rank", T, "§4.4, §4.3.3 (i)", "rank(E) = rank(CE) = I (sic)", "rank(E_d) = rank(C E_d) = 1",
     DESIGN_DC, "garbled in the seed (\"= I\" for 1); matches as 1"),
    ("thesis.uio_matrices", T, "§4.4", "H, T, A1, F, K (the numbers are lost)", "computed by symfdi (uio)",
     DCO, "garbled in the seed (matrices lost)"),
    ("thesis.uio_observable", T, "§4.4, §4.3.3 (ii)", "obsv(C, A1) full rank (A1 = A − E[(CE)ᵀCE]⁻¹(CE)ᵀCA)",
     "", DCO, ""),
    ("thesis.fault_sample", T, "§4.4, Fig 4.12", "additive fault at the 100th sample", "sample index 100 (t = 0.1 s)",
     DCO, "matches (input)"),
    ("thesis.fault_size", T, "§4.4", "— (fault size and channel not given)", "", DCO, ""),
    ("thesis.initial_error", T, "§4.4", "— (initial estimate not given)", "", DCO, ""),
    ("thesis.noise", T, "§4.4.2", "— (white-noise level not given)", "", DCO, ""),
    ("thesis.table42.LO.fault", T, "Table 4.2", "−0.002 to 0.004", "", DCO, ""),
    ("thesis.table42.KO.fault", T, "Table 4.2", "−0.01 to 0.025", "", DCO, ""),
    ("thesis.table42.UIO.fault", T, "Table 4.2", "−0.015 to 0.01", "", DCO, ""),
    ("thesis.table42.SMO.fault", T, "Table 4.2", "−0.015 to 0.05", "", DCO, ""),
    ("thesis.table42.LO.noise", T, "Table 4.2", "−0.04 to 0.06", "", DCO, ""),
    ("thesis.table42.KO.noise", T, "Table 4.2", "−0.05 to 0.05", "", DCO, ""),
    ("thesis.table42.UIO.noise", T, "Table 4.2", "−0.015 to 0.02", "", DCO, ""),
    ("thesis.table42.SMO.noise", T, "Table 4.2", "−0.01 to 0.01", "", DCO, ""),
    ("thesis.gain.KO", T, "Table 4.2, §4.3.2", "KO gain \"using correction matrix\" (recursive, Eqs 4.25–4.31)",
     "", DCO, ""),
    ("thesis.gain.SMO", T, "Table 4.2", "SMO gain by pole placement", "",
     DCO, ""),
    ("thesis.gain.UIO", T, "Table 4.2, §4.4", "UIO gain by pole placement (F Hurwitz)", "", DCO, ""),
    ("thesis.fig4_12_13", T, "Figs 4.12–4.13", "residuals of (a) LO (b) KO (c) UIO (d) SMO, fault and white noise",
     "dc_motor_fig4_12_fault.png, dc_motor_fig4_13_noise.png (four panels each)", DCO, "matches (figure contents)"),
    ("thesis.text_ko_highest", T, "§4.4 text", "fault: LO least, KO highest", "", DCO, ""),
    ("thesis.headline", T, "§4.4 text, §4.8", "noise: SMO least, LO highest (\"SMO superior\")", "", DCO, ""),
    ("thesis.rsmo_bound", T, "§4.7", "upper bound of the matched nonlinearity (formula lost)",
     "0.2 N m (bound), ρ = 0.25", DESIGN_DC, "garbled in the seed (formula lost); ours chosen"),
    ("thesis.rsmo_eig", T, "§4.7", "observer eigenvalues \"greater than the system\"",
     "eig(A − G C) in Re < −38.15, |λ| < 4382 1/s", DESIGN_DC, "matches (qualitative)"),
    ("thesis.rsmo_matching", T, "§4.5, Eqs 4.62, 4.67–4.68", "P > 0, A0 = A − G C Hurwitz, matched P E = Cᵀ Fᵀ",
     "", RSMO, ""),
    ("thesis.fault_500ms", T, "§4.7, Figs 4.16–4.17", "speed-sensor fault at 500 ms, residual above threshold at 500 ms",
     "", RSMO, ""),
    ("thesis.fig4_14_15", T, "Figs 4.14–4.15", "states estimated \"quite accurately\"", "", RSMO, ""),
    ("wheelchair.gear", W, "Wheelchair mechanism", "gear ratio 772 (reduction 1/772)", "Kg = 772", DESIGN_W,
     "matches (input)"),
    ("wheelchair.climb", W, "Introduction", "climb 10 cm; rear axle slides about 50 mm",
     "—", "—", "not modelled (hardware narrative, outside Eqs 1–4)"),
    ("wheelchair.Ts", W, "Wheelchair mechanism", "sampling period 17 ms", "17 ms", DESIGN_W, "matches (input)"),
    ("wheelchair.Mw", W, "Table 2", "Mw = 6.52 kg", "6.52 kg", DESIGN_W, "matches (input)"),
    ("wheelchair.L", W, "Table 2", "L = 0.29 m", "0.29 m", DESIGN_W, "matches (input)"),
    ("wheelchair.Kt", W, "Table 2", "Kt = 0.0239 N m/A", "0.0239 N m/A", DESIGN_W, "matches (input)"),
    ("wheelchair.Mb", W, "Table 2", "Mb = 84.16 kg", "84.16 kg", DESIGN_W, "matches (input)"),
    ("wheelchair.Jb", W, "Table 2", "Jb = 29.3 kg m²", "29.3 kg m²", DESIGN_W, "matches (input)"),
    ("wheelchair.r", W, "Table 2", "r = 0.305 m", "0.305 m", DESIGN_W, "matches (input)"),
    ("wheelchair.Kg", W, "Table 2", "Kg = 772", "772", DESIGN_W, "matches (input)"),
    ("wheelchair.Jm", W, "Table 2", "Jm = 7.0e-6 kg m²", "7.0e-6 kg m²", DESIGN_W, "matches (input)"),
    ("wheelchair.lost", W, "Table 2", "Jw, R, Kcf, Kcs (values lost; Kcf listed twice)",
     "Jw = 0.303 kg m², R = 0.5 Ω, Kcf = 1, Kcs = 5 N m s/rad", DESIGN_W, "garbled in the seed (estimates)"),
    ("wheelchair.C", W, "State-Space Model", "C = [1 −1 0 0; 0 0 1 0]", "C = [1 −1 0 0; 0 0 1 0]", DESIGN_W,
     "matches (input)"),
    ("wheelchair.C14", W, "Eq 14", "C = [1 −1 0 0; 0 0 1 2] (sic)", "C = [1 −1 0 0; 0 0 1 0]", DESIGN_W,
     "garbled in the seed (the 2 contradicts the State-Space Model's C)"),
    ("wheelchair.linearization", W, "State-Space Model", "sin φ = φ, cos φ = 1, φ̇² = 0 (upright)",
     "Jacobian of Eqs 1–2 at φ = θ = φ̇ = θ̇ = 0, v = 0", DESIGN_W, "matches"),
    ("wheelchair.A_structure", W, "State-Space Model", "A = [0 0 1 0; 0 0 0 1; A1 0 A2 A3; A4 0 A5 A6], B = [0; 0; B1; B2]",
     "", WCH, ""),
    ("wheelchair.dims", W, "after Eq 6, Eq 14", "q ≤ p ≤ n: q = 1 fault, p = 2 outputs, n = 4 states, m = 1 input",
     "n = 4, m = 1, p = 2, q = 1", DESIGN_W, "matches (input)"),
    ("wheelchair.D", W, "Simulation Results", "fault distribution D = B", "E_f = B (f_v added to v)", DESIGN_W,
     "matches (input)"),
    ("wheelchair.poles", W, "State-Space Model (implied)", "— (A's numbers are lost)", "", WCH, ""),
    ("wheelchair.rank", W, "after Eq 6", "rank(C D) = q (= 1)", "", WCH, ""),
    ("wheelchair.zeros", W, "after Eq 6", "invariant zeros of (A, D, C) in the open LHP", "", WCH, ""),
    ("wheelchair.canonical", W, "Simulation Results (canonical form)", "A fragments \"0.4464\", \"25\"", "", WCH, ""),
    ("wheelchair.D_canonical", W, "Simulation Results (canonical form)", "D = [0; 0; 0; …] (fragments \"0 0 0\")",
     "", WCH, ""),
    ("wheelchair.A11_stable", W, "after Eq 9", "A11 of the canonical form has stable eigenvalues", "", WCH, ""),
    ("wheelchair.G_l", W, "Simulation Results", "G_l entries \"50 … 50.51\"", "", WCH, ""),
    ("wheelchair.G_n", W, "Simulation Results", "G_n (numbers lost)", "computed by symfdi (smo-edwards-spurgeon)",
     WCH, "garbled in the seed"),
    ("wheelchair.rho", W, "Simulation Results", "ρ = 75", "ρ = 75", DESIGN_W, "matches (input)"),
    ("wheelchair.fig6", W, "Fig 6", "fault signals (a), (b): ±1 over 0–30 s", "", WCH, ""),
    ("wheelchair.fig7", W, "Fig 7", "reconstructed faults track the faults", "", WCH, ""),
    ("wheelchair.eq15", W, "Eq 15", "sensor-fault estimate f̂₀ from the equivalent injection", "", WCH, ""),
]

VERDICTS = ("matches", "fitted", "differs", "not stated", "garbled", "not modelled", "not yet")


def claims(folder: Path = HERE / "figures") -> dict[str, dict[str, str]]:
    """The notebooks' claims (``*.claims.json`` in ``folder``), merged."""
    out: dict[str, dict[str, str]] = {}
    for path in sorted(Path(folder).glob("*.claims.json")):
        out.update(json.loads(path.read_text(encoding="utf-8")))
    return out


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render(folder: Path = HERE / "figures") -> str:
    """The page docs/reproduction.md, from ROWS and the notebooks' claims."""
    found = claims(folder)
    lines = [
        "# Reproduction ledger",
        "",
        "Every quantitative claim of the two seeds — the thesis chapter [Thesis] and the",
        "wheelchair paper [Khooban2012] ([References](references.md)) — beside our value, where",
        "ours is computed and a verdict: *matches*, *fitted* (an unknown calibrated to it),",
        "*differs because …*, *not stated in the seed* (we chose it), *garbled in the seed*.",
        "Generated by `python notebooks/ledger.py` from the claims the notebooks write",
        "(`notebooks/figures/*.claims.json`); `tests/test_reproduction.py` fails when this page is",
        "stale. Do not edit it by hand.",
        "",
    ]
    for seed, title in ((T, "Thesis chapter 4: the DC servo motor"),
                        (W, "Wheelchair paper: the Edwards–Spurgeon SMO")):
        lines += [f"## {title}", "",
                  "| claim | where the seed states it | the seed | ours | where ours is computed | verdict |",
                  "|---|---|---|---|---|---|"]
        for key, s, where, value, ours, at, verdict in ROWS:
            if s != seed:
                continue
            c = found.get(key, {})
            ours, at = c.get("ours", ours) or "—", c.get("where", at)
            verdict = c.get("verdict", verdict) or "not yet computed (the notebook writes no claim)"
            lines.append("| " + " | ".join(_cell(x) for x in (key, where, value, ours, at, verdict)) + " |")
        lines.append("")
    orphans = sorted(set(found) - {r[0] for r in ROWS})
    if orphans:
        raise KeyError(f"claims without a ledger row: {orphans}; add them to ROWS in notebooks/ledger.py")
    return "\n".join(lines)


if __name__ == "__main__":
    PAGE.write_text(render(), encoding="utf-8")
    print(f"wrote {PAGE}")
