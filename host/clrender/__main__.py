from .cli import main

# Guarded: cluster worker processes start by importing the main module.
if __name__ == "__main__":
    raise SystemExit(main())
