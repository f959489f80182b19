"""The `ahbm` command."""


def main(argv=None):
    """Entry point."""
    print('ahbm')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
