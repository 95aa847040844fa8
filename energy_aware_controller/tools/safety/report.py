"""A Monte Carlo report: the campaign run and aggregated (JSON-ready), and its plot."""
from __future__ import annotations

import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ...config.controller_config import load_controller_config
from .aggregate import aggregate
from .case_metrics import OSCILLATION_LIMITS
from .case_sampling import GOAL_BOXES_M, SHOVE_DURATION_S, SHOVE_LINKS, SHOVE_MAX_FORCE_N
from .run_settings import RunSettings
from .shaping_variants import VARIANTS, campaign_variants


def run_report(seeds, settings: RunSettings, compare: bool = False, stream_path: Path | None = None,
               **campaign) -> dict:
    """Run the cases (and, with ``compare``, every variant of :data:`.shaping_variants.VARIANTS`) as a
    campaign (:func:`.campaign.run_campaign`, which takes ``campaign``'s keywords:
    ``cluster``, ``in_process``, ``resume``, ``progress_every_s``, ...) streaming to
    ``stream_path`` (default: a temporary file), and aggregate.

    Raises:
        campaign_errors.CampaignError, campaign_errors.CaseFailed: see :func:`.campaign.run_campaign`.
    """
    from . import campaign as campaigns
    from .case_stream import STREAM_FILE
    from .package_fingerprint import package_fingerprint

    started = time.perf_counter()
    seeds = [int(s) for s in seeds]
    variants = campaign_variants(settings, compare)
    with tempfile.TemporaryDirectory(prefix="eac-campaign-") as scratch:
        path = Path(stream_path) if stream_path is not None else Path(scratch) / STREAM_FILE
        done = campaigns.run_campaign(seeds, variants, path, **campaign)
    results = done.cases["as_configured"]
    e_max = load_controller_config(settings.resolved_config()).energy_limit_j
    report = {"settings": {**asdict(settings), "config_file": str(settings.resolved_config()), "seeds": seeds,
                           "shove_links": SHOVE_LINKS, "shove_max_force_n": SHOVE_MAX_FORCE_N,
                           "shove_duration_s": SHOVE_DURATION_S, "goal_boxes_m": GOAL_BOXES_M,
                           "rate_limit_nm_per_s": results[0]["rate_limit_nm_per_s"]},
              "aggregate": aggregate(results, e_max), "cases": results}
    if compare:
        report["variants"] = {name: {"settings": changes, "aggregate": aggregate(done.cases[name], e_max),
                                     "cases": done.cases[name]}
                              for name, changes in VARIANTS.items()}
    report["campaign"] = {"where": done.where, "cases_run": done.ran, "cases_resumed": done.resumed,
                          "stream": str(path) if stream_path is not None else None,
                          "package_fingerprint": package_fingerprint()}
    report["wall_time_s"] = time.perf_counter() - started
    return report


# ---------------------------------------------------------------------------------- report
def plot_report(report: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {"as configured": report["cases"]}
    runs.update({name: variant["cases"] for name, variant in report.get("variants", {}).items()})
    e_max = report["aggregate"]["e_max_j"]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    ax = axes[0, 0]
    for (label, cases), marker in zip(runs.items(), ("o", "x", "+")):
        for wall, colour in zip(cases[0]["clearance_m"], ("C0", "C1", "C2")):
            values = [c["clearance_m"][wall] if c["clearance_m"][wall] is not None else np.nan for c in cases]
            ax.plot(np.array(values) * 1000, marker, color=colour, ms=4, ls="none", label=f"{wall}, {label}")
    ax.axhline(0.0, color="k", lw=1)
    ax.set(title="closest approach to each wall (< 0 = penetration)", xlabel="case", ylabel="clearance (mm)")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    cases = report["cases"]
    ax.plot([c["max_stored_energy_outside_shoves_j"] for c in cases], "o", ms=4, label="shove-free ticks")
    ax.plot([c["max_stored_energy_after_recovery_j"] for c in cases], "s", ms=3, label="after T ≤ E_max again")
    ax.plot([c["max_stored_energy_during_shoves_j"] for c in cases], ".", ms=4, alpha=0.5, label="during shoves")
    ax.axhline(e_max, color="r", lw=1, label="E_max")
    ax.set(title="largest stored energy T + λU", xlabel="case", ylabel="J", yscale="log")
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    ratios = np.array([c["max_torque_over_limit"] for c in cases])
    ax.boxplot(ratios, tick_labels=[f"A{i + 1}" for i in range(ratios.shape[1])])
    ax.axhline(1.0, color="r", lw=1)
    ax.set(title="largest |τ| / limit per case", ylabel="ratio")
    ax = axes[1, 1]
    ax.plot([c["oscillation_index_per_s"] for c in cases], "o", ms=4, label="extra wall-normal reversals / s in zone")
    ax.plot([c["high_frequency_torque_rms_nm"] for c in cases], ".", ms=4,
            label="commanded torque RMS above 5 Hz, worst joint, whole run (N m)")
    ax.plot([c["high_frequency_torque_rms_outside_shove_nm"] for c in cases], "x", ms=4,
            label="... outside the shove (N m)")
    ax.axhline(OSCILLATION_LIMITS.max_command_high_frequency_rms_nm, color="r", lw=1)
    ax.set(title="oscillation", xlabel="case", yscale="log")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
