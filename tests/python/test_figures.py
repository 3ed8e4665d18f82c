"""The demo's figures and animation, drawn from the session's paper run (no second simulation)."""

import io
import re

import numpy as np
import pytest
from PIL import Image

import cosim
import figures

LENGTHS = (0.4, 0.4, 0.4)


@pytest.fixture(scope="module")
def drawn(paper_run, fmu_paths, tmp_path_factory):
    """The demo's output directory, written by its main() with the session's paper run standing
    in for every simulation (the drawing and the writing are the demo's own)."""
    out = tmp_path_factory.mktemp("demo")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(figures, "run_all", lambda jobs, workers: [paper_run] * len(jobs))
        assert figures.main(["--fmu-dir", str(fmu_paths[cosim.ALLOCATOR].parent),
                             "--out", str(out)]) == 0
    return out


def test_demo_writes_every_file_it_lists(drawn):
    listed = re.findall(r"^  (\S+\.[a-z]+) ", figures.__doc__, flags=re.M)
    assert {"paper.gif", "fig7_methods_error.png", "summary.txt"} <= set(listed)
    missing = [name for name in listed if not (drawn / name).is_file()]
    assert not missing, f"the demo did not write {missing}"
    unlisted = sorted({p.name for p in drawn.iterdir()} - set(listed))
    assert not unlisted, f"the demo writes {unlisted}, which its docstring does not describe"


@pytest.mark.parametrize("name", ["fig4_first_move.png", "fig5_second_move.png",
                                  "fig6_joints_effector.png", "fig7_methods_error.png"])
def test_each_figure_is_a_small_png(drawn, name):
    path = drawn / name
    with Image.open(path) as im:
        assert im.format == "PNG"
        w, h = im.size
    assert w >= 500 and h >= 300, f"{name} is only {w}×{h} px"
    assert path.stat().st_size < 1_000_000, f"{name} is {path.stat().st_size} bytes"


def test_animation_is_short_small_and_moves(drawn):
    path = drawn / "paper.gif"
    assert path.stat().st_size < 1_000_000, f"paper.gif is {path.stat().st_size} bytes"
    with Image.open(path) as im:
        assert im.format == "GIF"
        durations, frames = [], []
        for i in range(im.n_frames):
            im.seek(i)
            durations.append(im.info["duration"])
            if i in (0, im.n_frames // 4, im.n_frames - 1):
                frames.append(np.asarray(im.convert("RGB"), dtype=int))
    assert len(durations) >= 30, f"only {len(durations)} frames"
    assert 2.0 <= sum(durations) / 1000 <= 15.0, f"plays {sum(durations) / 1000:g} s"
    # the arm unfolds: the first frame differs from a later one and from the last
    assert np.abs(frames[0] - frames[1]).sum() > 0 and np.abs(frames[0] - frames[2]).sum() > 0


def test_animation_covers_both_movements_and_their_end_times(paper_run):
    movements = figures.frame_times(paper_run, step=0.15, rest=1.0)
    assert len(movements) == len(paper_run.segments)
    for times, (t_end, _) in zip(movements, paper_run.segments):
        assert times[-1] == pytest.approx(t_end)  # the state at which the paper's error is stated
        assert np.all(np.diff(times) > 0)


def test_intermediate_arms_lie_on_the_motion_not_on_the_final_state(paper_run):
    k0, k1 = 0, paper_run.index(cosim.SEGMENT_ENDS[0])
    k_rest = figures.rest_index(paper_run, k0, k1)
    assert paper_run.t[k_rest] < cosim.SEGMENT_ENDS[0] - 5, "the arm never comes to rest"
    ks = figures.motion_samples(paper_run, k0, k_rest, 8)
    assert len(ks) == 8 and all(k0 < k < k_rest for k in ks)
    final = figures.joint_positions(paper_run.q[k1], LENGTHS)
    apart = [np.max(np.abs(figures.joint_positions(paper_run.q[k], LENGTHS) - final)) for k in ks]
    assert min(apart[:-1]) > 0.01, f"intermediate arms on the final state: {apart}"


def test_folded_joints_are_grouped_by_position():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    figures.mark_joints(ax, np.array(cosim.Q0), LENGTHS, "g")
    labels = sorted(t.get_text() for t in ax.texts)
    plt.close(fig)
    assert labels == ["joint 1 + joint 3", "joint 2 + end effector"]


def test_progress_line_has_bench_quality_form():
    p = figures.Progress("demo", 7, stream=io.StringIO())
    assert p.line(0, 0.4) == "demo: 0/7 runs, 0 s elapsed, ? s left"
    assert p.line(2, 10.0) == "demo: 2/7 runs, 10 s elapsed, ~25 s left"
    p.update(3)
    p.finish()
    lines = p.stream.getvalue().splitlines()  # not a terminal: one line per update
    assert lines[0].startswith("demo: 3/7 runs, ") and lines[1].startswith("demo: 7 runs in ")
