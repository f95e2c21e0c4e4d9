"""``dvao train`` takes its defaults from the configs instead of re-typing them."""

import argparse
import dataclasses

from dvao.cli import train as train_cli
from dvao.nn import ModelConfig
from dvao.train.config import TrainConfig


def _parse(*extra):
    parser = argparse.ArgumentParser()
    train_cli.register(parser.add_subparsers())
    return parser, parser.parse_args(["train", "--data", "d", "--out", "o", *extra])


def test_training_defaults_are_the_train_configs():
    _, args = _parse()
    want = TrainConfig()
    for f in dataclasses.fields(TrainConfig):
        if hasattr(args, f.name) and f.name != "data":
            assert getattr(args, f.name) == getattr(want, f.name), f.name
    assert args.no_augment is (not want.augment)


def test_network_options_left_out_take_the_model_configs():
    _, args = _parse()
    assert all(getattr(args, k) is None for k in train_cli._MODEL_OPTIONS)
    _, args = _parse("--filters", "8")
    assert args.filters == 8
    parser, _ = _parse()
    sub = parser._subparsers._group_actions[0].choices["train"]
    assert f"(default {ModelConfig().injection})" in sub.format_help()
