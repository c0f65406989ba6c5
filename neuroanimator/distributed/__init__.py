"""Embarrassingly parallel work on Ray (the `distributed` extra). `RayRunner.map(fn, items)`
runs `fn` on every item as a Ray task, on a local cluster it starts itself or on one it
joins (`address`), and yields the results in the items' order; a task whose worker dies is
retried, never run twice into the result, so what it assembles is what one process would.
`data.generate(..., map=runner.map)` samples a dataset's shards this way."""

from ._ray import MAX_RETRIES as MAX_RETRIES
from ._ray import RayRunner as RayRunner
from ._ray import check_available as check_available
