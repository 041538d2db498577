"""Reading a run's TensorBoard event files the way TensorBoard does."""

from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator


def tensorboard_scalars(run: Path, tag: str) -> list[tuple[int, float]]:
    """(step, value) of each event of scalar `tag` under the run's tensorboard/ folder."""
    events = EventAccumulator(str(Path(run) / "tensorboard"))
    events.Reload()
    return [(event.step, event.value) for event in events.Scalars(tag)]
