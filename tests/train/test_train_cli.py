import json

from dvao.cli.main import main


def test_train_evaluate_and_model_info_commands(synthetic_data, tmp_path, capsys):
    run = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--data",
                str(synthetic_data),
                "--out",
                str(run),
                "--filters",
                "4",
                "--max-filters",
                "8",
                "--steps",
                "4",
                "--val-every",
                "2",
                "--threads",
                "1",
                "--no-progress",
                "--json",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["steps"] == 4 and summary["train_items"] == 4 and summary["val_items"] == 2
    assert (
        main(["evaluate", "--data", str(synthetic_data), "--model", str(run), "--no-lao", "--json"])
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    assert result["items"] == 2 and set(result["summary"]) == {"model"}
    assert main(["model", "info", str(run), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["config"]["filters"] == 4 and info["parameters"] > 0
    assert info["validation"]["model"]["ssim2d"] == summary["best"]["ssim2d"]


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["train", "--data", str(tmp_path / "missing"), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dvao: error:") and err.count("\n") == 1
    assert main(["model", "info", str(tmp_path / "nothing.safetensors")]) == 2
    assert capsys.readouterr().err.startswith("dvao: error:")
