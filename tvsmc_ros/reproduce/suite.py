"""The experiments of section 3, each one ``tvsmc run`` through the ROS graph in lockstep.

Every experiment names the paper's figures it stands for and the parameters it changes from
``config/params.yaml`` (the paper's section 3 values). ``short=True`` gives the shortened
configuration CI runs (fewer, shorter runs; same code path).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: Table 1 of the paper as read from the extraction:
#: controller -> (IAE j1, IAE j2, ISV j1, ISV j2).
PAPER_TABLE1: dict[str, tuple[float, float, float, float]] = {
    "atvsmc": (0.338, 0.396, 0.104, 0.157),
    "anftsmc": (0.425, 0.493, 0.177, 0.248),
    "aitsmc": (0.748, 0.616, 0.343, 0.481),
}


@dataclass(frozen=True)
class Experiment:
    """One run: a name (also its folder), the controller, parameter overrides, figures."""

    name: str
    controller: str
    group: str
    figures: str
    tf: float = 1.0
    gravity_form: str = "printed"
    sets: dict[str, Any] = field(default_factory=dict)

    def run_args(self, duration: float) -> list[str]:
        """Arguments of ``tvsmc run`` for this experiment (without --out)."""
        args = [
            "--controller",
            self.controller,
            "--duration",
            f"{duration:g}",
            "--gravity-form",
            self.gravity_form,
            "--quiet",
            "--no-plots",
        ]
        if self.controller in ("rtvsmc", "atvsmc"):
            args += ["--tf", f"{self.tf:g}"]
        for key, value in self.sets.items():
            args += ["--set", f"{key}={value}"]
        return args


def suite(short: bool = False) -> list[Experiment]:
    """The experiment list (``short``: the CI subset)."""
    exps = [
        Experiment("rtvsmc", "rtvsmc", "rtvsmc", "sec 3.1, figs 2-6"),
        Experiment("atvsmc", "atvsmc", "atvsmc", "sec 3.2, figs 11-16"),
        Experiment("anftsmc", "anftsmc", "comparison", "sec 3.3, figs 17-19, Table 1"),
        Experiment("aitsmc", "aitsmc", "comparison", "sec 3.3, figs 17-19, Table 1"),
    ]
    if short:
        return exps + [
            Experiment("rtvsmc_tf2", "rtvsmc", "tf", "figs 7-8", tf=2.0),
            Experiment(
                "rtvsmc_physical", "rtvsmc", "gravity", "gravity form", gravity_form="physical"
            ),
        ]
    exps += [
        Experiment("rtvsmc_tf2", "rtvsmc", "tf", "figs 7-8", tf=2.0),
        Experiment("rtvsmc_tf3", "rtvsmc", "tf", "figs 7-8", tf=3.0),
        Experiment("rtvsmc_n2", "rtvsmc", "n", "figs 9-10", sets={"controller.n": 2.0}),
        Experiment("rtvsmc_n3", "rtvsmc", "n", "figs 9-10", sets={"controller.n": 3.0}),
        Experiment("rtvsmc_n4", "rtvsmc", "n", "figs 9-10", sets={"controller.n": 4.0}),
        Experiment("ctpd", "ctpd", "baseline", "everyday baseline (not in the paper)"),
        Experiment("rtvsmc_physical", "rtvsmc", "gravity", "gravity form", gravity_form="physical"),
        Experiment("atvsmc_physical", "atvsmc", "gravity", "gravity form", gravity_form="physical"),
    ]
    return exps
