"""Records for identification: CSV in and out, resampling, and bad data refused by name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from flexlink_ident.data import IdentData, load_csv, load_data, write_csv
from flexlink_ident.errors import DataError


def _record(n: int = 3000, dt: float = 1e-3) -> IdentData:
    t = np.arange(n, dtype=np.float64) * dt
    return IdentData(
        time_s=t,
        input=np.where(t > 0.1, 0.2, 0.0),
        input_kind="current",
        hub_angle_rad=0.3 * np.sin(2 * np.pi * 0.7 * t),
        tip_deflection_m=1e-3 * np.sin(2 * np.pi * 9.0 * t),
        dt_s=dt,
        source="test",
    )


def _write(path: Path, header: str, rows: list[list[float]]) -> Path:
    path.write_text(
        header + "\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in rows) + "\n"
    )
    return path


def test_csv_round_trip_is_exact(tmp_path: Path) -> None:
    data = _record()
    back = load_csv(write_csv(data, tmp_path / "r.csv"))
    assert back.input_kind == "current" and back.notes == []
    for name in ("time_s", "input", "hub_angle_rad", "tip_deflection_m"):
        np.testing.assert_array_equal(getattr(back, name), getattr(data, name))


def test_500_hz_and_uneven_sampling_are_resampled_and_say_so(tmp_path: Path) -> None:
    t = np.arange(0, 2.0, 2e-3)
    rows = [[ti, np.sin(ti), 1e-3 * ti, 1.0 if ti >= 0.5 else 0.0] for ti in t]
    data = load_csv(
        _write(tmp_path / "a.csv", "t_s,hub_angle_rad,tip_deflection_m,voltage_v", rows)
    )
    assert data.input_kind == "voltage" and data.dt_s == 1e-3
    assert any("sampled at 500 Hz" in n and "resampled to 1000 Hz" in n for n in data.notes)
    np.testing.assert_allclose(data.hub_angle_rad, np.sin(data.time_s), atol=1e-6)  # linear
    assert data.input[499] == 0.0 and data.input[500] == 1.0  # the input held, not smeared
    rng = np.random.default_rng(1)
    tu = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 2500))
    rows = [[ti, ti, 0.0, 0.1] for ti in tu]
    data = load_csv(
        _write(tmp_path / "u.csv", "t_s,hub_angle_rad,tip_deflection_m,current_a", rows)
    )
    assert any(n.startswith("uneven sampling") for n in data.notes)
    np.testing.assert_allclose(np.diff(data.time_s), 1e-3)


def test_current_ref_is_the_input_when_given(tmp_path: Path) -> None:
    rows = [[k * 1e-3, 0.0, 0.0, 0.5, 0.25] for k in range(1500)]
    header = "t_s,hub_angle_rad,tip_deflection_m,current_a,current_ref_a"
    data = load_csv(_write(tmp_path / "c.csv", header, rows))
    assert np.all(data.input == 0.25) and any("current_ref_a" in n for n in data.notes)


@pytest.mark.parametrize(
    ("header", "rows", "message"),
    [
        ("t_s,hub_angle_rad,current_a", [[0.0, 0.0, 1.0]], "missing column 'tip_deflection_m'"),
        ("t_s,hub_angle_rad,tip_deflection_m", [[0.0, 0.0, 0.0]], "missing input column"),
        (
            "t_s,hub_angle_rad,tip_deflection_m,current_a",
            [[k * 1e-3, 0.0, float("nan") if k == 7 else 0.0, 1.0] for k in range(2000)],
            "row 9, column 'tip_deflection_m': value 'nan' is not finite",
        ),
        (
            "t_s,hub_angle_rad,tip_deflection_m,current_a",
            [[(k if k != 10 else 5) * 1e-3, 0.0, 0.0, 1.0] for k in range(2000)],
            "time t_s is not increasing at row 12",
        ),
        (
            "t_s,hub_angle_rad,tip_deflection_m,current_a",
            [[k * 1e-3, 0.0, 0.0, 1.0] for k in range(300)],
            "record too short",
        ),
        (
            "t_s,hub_angle_rad,tip_deflection_m,current_a",
            [[k * 1e-3, 0.0, 0.0, 0.0] for k in range(2000)],
            "input is zero throughout",
        ),
    ],
)
def test_bad_csv_is_refused_naming_the_problem(
    tmp_path: Path, header: str, rows: list[list[float]], message: str
) -> None:
    with pytest.raises(DataError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_csv(_write(tmp_path / "bad.csv", header, rows))


def test_text_that_is_not_a_number_and_missing_files(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    path.write_text("t_s,hub_angle_rad,tip_deflection_m,current_a\n0.0,abc,0,1\n")
    with pytest.raises(DataError, match="row 2, column 'hub_angle_rad': 'abc' is not a number"):
        load_csv(path)
    with pytest.raises(DataError, match="does not exist"):
        load_data(tmp_path / "nope.csv")
    with pytest.raises(DataError, match=r"no \.mcap"):
        (tmp_path / "emptybag").mkdir()
        load_data(tmp_path / "emptybag")
