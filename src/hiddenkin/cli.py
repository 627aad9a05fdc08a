"""The `hiddenkin` command line."""


def main(argv: list[str] | None = None) -> int:
    raise SystemExit("hiddenkin: no sub-commands yet")
