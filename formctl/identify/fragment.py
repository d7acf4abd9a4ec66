"""The identified plant as a scenario's ``plant:`` YAML fragment and as ``--set`` arguments."""

from __future__ import annotations

from pathlib import Path

from formctl.identify.estimates import Identified

#: Name of the fragment `formctl identify` writes in the run folder unless told otherwise.
FRAGMENT = "identified-plant.yaml"


def fragment(fit: Identified, source: str) -> str:
    """The ``plant:`` YAML fragment of ``fit``, with a comment naming the recording and each
    value's 95 % interval (same fit, same bytes)."""
    import yaml

    lines = [f"# plant identified by formctl identify from {source}"]
    d = fit.delay_ticks
    lines.append(f"# command_delay {d.value:g} ticks [{d.low:g}, {d.high:g}] of dt = {fit.dt:g} s")
    for name, c in fit.channels.items():
        t, k = c.tau, c.efficiency
        lines.append(
            f"# {name}: tau {t.value:.4g} s [{t.low:.4g}, {t.high:.4g}], efficiency "
            f"{k.value:.4g} [{k.low:.4g}, {k.high:.4g}], R² {c.r2:.6f}"
        )
    if (s := fit.slip) is not None:
        lines.append(f"# slip {s.value:.3g} m/s [{s.low:.3g}, {s.high:.3g}]")
    if (n := fit.wheel_noise) is not None:
        lines.append(f"# wheel noise {n.value:.3g} steps/s [{n.low:.3g}, {n.high:.3g}]")
    lines.append("# as overrides: " + " ".join(f"--set '{a}'" for a in set_args(fit)))
    body = yaml.safe_dump({"plant": fit.plant()}, sort_keys=False, default_flow_style=False)
    return "\n".join(lines) + "\n" + body


def set_args(fit: Identified) -> list[str]:
    """The ``--set`` arguments of `formctl run` and `formctl sweep` that give a scenario the
    identified plant."""
    p = fit.plant()
    eff = ", ".join(f"{c}: {{bias: {e['bias']:g}}}" for c, e in p["efficiency"][0].items())
    out = [
        f"plant.command_delay={p['command_delay']:g}",
        f"plant.actuator_tau={p['actuator_tau']:g}",
        f"plant.efficiency=[{{{eff}}}]",
    ]
    if "wheel_noise" in p:
        out.append(f"plant.wheel_noise={p['wheel_noise']:g}")
    if "slip" in p:
        out.append(f"plant.slip=[{{bias: {p['slip'][0]['bias']:g}}}]")
    return out


def write_fragment(target: Path, text: str) -> None:
    """Write ``text`` to ``target`` atomically (a temporary name beside it, then rename)."""
    import os
    import tempfile

    from formctl.errors import RunError

    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, target)
    except OSError as exc:
        raise RunError(f"{target}: cannot write: {exc.strerror or exc}") from None
