"""The `gears` command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.hand.model_file import HandModelFileError
from pipeline.safe_pickle import UnsafePickleError


def _hand_data(model: str | None):
    from pipeline.hand.model_file import read_hand_model
    from pipeline.hand.open_hand.build import build_open_hand

    return read_hand_model(model) if model else build_open_hand()


def cmd_hand_export(args: argparse.Namespace) -> int:
    from pipeline.hand.model_file import write_hand_model

    out = Path(args.out)
    if out.suffix.lower() != ".pkl":
        raise SystemExit(f"{out}: the hand model is written as a MANO-format .pkl")
    write_hand_model(_hand_data(None), out)
    print(f"wrote {out}")
    return 0


def cmd_hand_render(args: argparse.Namespace) -> int:
    from pipeline.hand.open_hand.export import render_hand

    out = render_hand(_hand_data(args.model), args.out)
    print(f"wrote {out}")
    return 0


def cmd_hand_info(args: argparse.Namespace) -> int:
    import json

    from pipeline.hand.open_hand.export import hand_summary

    print(json.dumps(hand_summary(_hand_data(args.model)), indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gears", description="GEARS hand-object interaction synthesis")
    sub = parser.add_subparsers(dest="command", required=True)
    hand = sub.add_parser("hand", help="the hand model").add_subparsers(dest="hand_command", required=True)
    export = hand.add_parser("export", help="write the open MANO-format right hand")
    export.add_argument("--out", required=True, help="output .pkl path")
    export.set_defaults(func=cmd_hand_export)
    render = hand.add_parser("render", help="draw a hand model at rest and in poses (PNG)")
    render.add_argument("--out", required=True, help="output .png path")
    render.add_argument("--model", help="MANO-format file to draw (default: the open hand)")
    render.set_defaults(func=cmd_hand_render)
    info = hand.add_parser("info", help="print a hand model's measurements and mesh checks")
    info.add_argument("--model", help="MANO-format file (default: the open hand)")
    info.set_defaults(func=cmd_hand_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (HandModelFileError, UnsafePickleError, FileNotFoundError) as exc:
        print(f"gears: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
