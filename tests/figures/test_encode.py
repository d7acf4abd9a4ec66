"""`formctl.figures.encode.write_png` gives the pixels ``Figure.savefig(format="png")`` gives,
for a figure laid out like formctl's (constrained layout, titles, labels, a legend, lines)."""

from __future__ import annotations

import io

import matplotlib
import numpy as np
from PIL import Image

matplotlib.use("Agg")

from matplotlib.figure import Figure  # noqa: E402

from formctl.figures.encode import write_png  # noqa: E402
from formctl.results.store import PNG_DPI  # noqa: E402


def _figure() -> Figure:
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    t = np.linspace(0.0, 60.0, 2000)
    for k in range(3):
        ax1.plot(t, np.exp(-t / 10) * np.cos(t + k), label=f"robot {k}")
    ax1.set(xlabel="t [s]", ylabel="formation error [m]", title="Fig. 3a")
    ax1.legend()
    ax2.plot(np.cos(t / 10), np.sin(t / 10))
    ax2.set(xlabel="x [m]", ylabel="y [m]", title="Fig. 2", aspect="equal")
    fig.suptitle("column3 — steady regime t ≥ 10 s")
    return fig


def _pixels(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGBA"))


def test_write_png_gives_savefigs_pixels_opaque_and_without_metadata():
    ours, theirs = io.BytesIO(), io.BytesIO()
    write_png(_figure(), ours, PNG_DPI, {"Software": None})
    _figure().savefig(theirs, format="png", dpi=PNG_DPI, metadata={"Software": None})
    a, b = _pixels(ours.getvalue()), _pixels(theirs.getvalue())
    assert a.shape == b.shape == (round(4.0 * PNG_DPI), round(6.4 * PNG_DPI), 4)
    assert np.array_equal(a, b)
    image = Image.open(io.BytesIO(ours.getvalue()))
    assert image.mode == "RGB" and not image.text  # opaque: no alpha; no version or date
    again = io.BytesIO()
    write_png(_figure(), again, PNG_DPI, {"Software": None})
    assert again.getvalue() == ours.getvalue()  # same figure, same bytes
