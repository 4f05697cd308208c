"""The one figure writer (:func:`flexjoint.plots.write_figure`): atomic, durable, reproducible."""

from __future__ import annotations

import os

import pytest
from matplotlib.figure import Figure

from flexjoint.plots import FIGURE_TYPES, write_figure


def _figure() -> Figure:
    fig = Figure(figsize=(3, 2))
    ax = fig.add_subplot()
    ax.plot([0, 1, 2], [0, 1, 0], label="a")
    ax.set_title("t")
    ax.legend()
    return fig


@pytest.mark.parametrize("ext", FIGURE_TYPES)
def test_the_same_figure_gives_the_same_bytes(tmp_path, ext):
    a, b = tmp_path / f"a.{ext}", tmp_path / f"b.{ext}"
    write_figure(_figure(), a)
    write_figure(_figure(), b)
    assert a.read_bytes() == b.read_bytes() and a.stat().st_size > 500
    mask = os.umask(0)
    os.umask(mask)
    assert a.stat().st_mode & 0o777 == 0o666 & ~mask
    assert sorted(p.name for p in tmp_path.iterdir()) == [a.name, b.name]  # no temporary left


def test_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "f.png"
    write_figure(_figure(), path)
    before = path.read_bytes()
    fig = _figure()

    def broken(*args, **kwargs):
        with open(args[0], "wb") as fh:
            fh.write(b"half")
        raise KeyboardInterrupt

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(KeyboardInterrupt):
        write_figure(fig, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_an_unknown_suffix_is_refused(tmp_path):
    with pytest.raises(ValueError, match="figure formats"):
        write_figure(_figure(), tmp_path / "f.jpeg")
    assert list(tmp_path.iterdir()) == []
