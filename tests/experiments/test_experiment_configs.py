"""The experiment scripts read configs/experiments/<name>.yaml (jsonargparse style)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

pytest.importorskip("jsonargparse")

ROOT = Path(__file__).resolve().parents[2]

#: experiment smoke tests: a few seconds each (still run by default and in CI)
pytestmark = pytest.mark.slow
SCRIPTS = ("paper_tables", "benchmark", "slsqp_compare")
INT_KEY = {"paper_tables": "seed", "benchmark": "threads", "slsqp_compare": "frames"}



def _run(mod, argv, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as e:
        mod.main(argv)
    out = capsys.readouterr()
    return e.value.code or 0, out.out, out.err


@pytest.mark.parametrize("name", SCRIPTS)
def test_config_holds_every_option_and_overrides_win(name, capsys, load_experiment):
    mod = load_experiment(name)
    shipped = yaml.safe_load((ROOT / "configs" / "experiments" / f"{name}.yaml").read_text())
    rc, out, _ = _run(mod, ["--print_config", "--out", "elsewhere/"], capsys)
    assert rc == 0
    printed = yaml.safe_load(out)
    printed.pop("config", None)
    assert set(printed) == set(shipped)  # every option is in the YAML
    assert printed["out"] == "elsewhere/"
    assert {k: v for k, v in printed.items() if k != "out"} == \
        {k: v for k, v in shipped.items() if k != "out"}


@pytest.mark.parametrize("name", SCRIPTS)
def test_bad_config_is_named_before_work(name, tmp_path, capsys, load_experiment):
    mod = load_experiment(name)
    for text, needle in (("no_such_option: 1\n", "no_such_option"),
                         (f"{INT_KEY[name]}: many\n", INT_KEY[name])):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        # --print_config: even a config that parsed would only be printed, never run
        rc, _, err = _run(mod, ["--config", str(bad), "--print_config"], capsys)
        assert rc == 2 and needle in err
    rc, _, err = _run(mod, ["--config", str(tmp_path / "missing.yaml"), "--print_config"],
                      capsys)
    assert rc == 2 and "missing.yaml" in err
    assert not (tmp_path / "results").exists()
