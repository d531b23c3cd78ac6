"""`python -m training ...`: the same commands as `markerflow train ...`."""

from services.cli.train_cmd import train_app

if __name__ == "__main__":
    train_app()
