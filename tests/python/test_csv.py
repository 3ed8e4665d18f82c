"""out/results.csv: every method's run in one file, a method column, rows at the chosen
interval, and the targets as typed."""

import csv

import numpy as np

import cosim


def test_csv_of_several_methods(fmu_paths, tmp_path):
    runs = [cosim.run(fmu_paths[cosim.ALLOCATOR].parent, method=m, stop_time=0.2, progress=False)
            for m in (0, 2)]
    path = tmp_path / "results.csv"
    cosim.write_csv(path, runs, interval=0.05)
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == list(cosim.CSV_COLUMNS) and rows[0][0] == "method"
    body = rows[1:]
    for run in runs:
        mine = [r for r in body if r[0] == run.method_label]
        # t = 0, 0.05, ..., 0.2: five rows, the last one the final state
        t = [float(r[1]) for r in mine]
        np.testing.assert_allclose(t, [0.0, 0.05, 0.1, 0.15, 0.2], atol=1e-12)
        k = run.index(0.1)
        got = np.array([float(v) for v in mine[2][1:]])
        want = run.data[k, [cosim.COL[c] for c in cosim.CSV_COLUMNS[1:]]]
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-300)
        # the target the user typed: -1.2, not the float sum -1.2000000000000002
        assert {r[cosim.CSV_COLUMNS.index("yref1")] for r in mine} == {"-1.2"}
    assert len(body) == 10 and len({r[0] for r in body}) == 2
