"""``python -m sil_sumo``: the CLI (Ctrl-C while it starts is one line, exit 130)."""
try:
    from sil_sumo.cli import main
except KeyboardInterrupt:
    import sys

    print("interrupted", file=sys.stderr)
    raise SystemExit(130) from None

raise SystemExit(main())
