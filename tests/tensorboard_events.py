"""Reading a run's TensorBoard event files the way TensorBoard does."""

from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator


def _events(run: Path) -> EventAccumulator:
    events = EventAccumulator(str(Path(run) / "tensorboard"))
    events.Reload()
    return events


def tensorboard_scalars(run: Path, tag: str) -> list[tuple[int, float]]:
    """(step, value) of each event of scalar `tag` under the run's tensorboard/ folder."""
    return [(event.step, event.value) for event in _events(run).Scalars(tag)]


def tensorboard_images(run: Path, tag: str) -> list[tuple[int, bytes]]:
    """(step, encoded image: PNG or animated GIF) of each event of image `tag`."""
    return [(event.step, event.encoded_image_string) for event in _events(run).Images(tag)]
