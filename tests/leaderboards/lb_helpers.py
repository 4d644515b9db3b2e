"""Hand-written scores for tests, in the shape ``metrics.score`` returns."""


def scores(fs=1.0, iv=0.5, cp=90.0):
    return {
        "FS": {"value": fs, "unit": "mm/frame", "definition": "FS@chois-v1", "higher_is_better": False},
        "IV": {"value": iv, "unit": "cm^3", "definition": "IV@zerohoi-hand-v1", "higher_is_better": False},
        "CP": {"value": cp, "unit": "%", "definition": "CP@chois-v1", "higher_is_better": True},
    }


def square_or_die(x):
    """A picklable worker function: x squared, and a hard crash of the worker process for x < 0."""
    import os

    if x < 0:
        os._exit(13)
    return x * x
