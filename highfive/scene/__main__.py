"""``python -m highfive.scene``: validate, export and generate scenario files.

    python -m highfive.scene validate FILE [FILE ...]
    python -m highfive.scene export FILE|NAME [--seed N] --out scene.json
    python -m highfive.scene generate arch|rooms|missions|dynamic [--seed N] --out FILE.yaml

Exit codes: 0 success; 2 bad input (one line on stderr naming the file and field).
"""

from __future__ import annotations

import argparse
import sys

from highfive.scene import GENERATORS, ScenarioError, export, generate, get_scenario
from highfive.scene.model import load_scenario, save_scenario
from highfive.util import atomic_write_json


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m highfive.scene", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("validate", help="check scenario files")
    p.add_argument("files", nargs="+")
    p = sub.add_parser("export", help="write the resolved primitives as JSON")
    p.add_argument("scenario", help=f"a scenario file or one of {', '.join(GENERATORS)}")
    p.add_argument("--seed", type=int, default=None, help="generator seed (names only)")
    p.add_argument("--out", required=True)
    p = sub.add_parser("generate", help="write a generated scenario as YAML")
    p.add_argument("name", choices=tuple(GENERATORS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    try:
        if args.command == "validate":
            for f in args.files:
                s = load_scenario(f)
                print(f"{f}: ok ({len(s.walls)} walls, {len(s.obstacles)} obstacles, "
                      f"{len(s.missions)} missions)")
        elif args.command == "export":
            atomic_write_json(args.out, export(get_scenario(args.scenario, args.seed)))
            print(f"wrote {args.out}")
        else:
            save_scenario(generate(args.name, args.seed), args.out)
            print(f"wrote {args.out}")
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"error: {getattr(e, 'filename', '') or ''}: {e.strerror or e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
