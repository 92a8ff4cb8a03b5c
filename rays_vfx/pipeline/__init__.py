"""The one pipeline: nodes and graphs, the render graph, a frame's steps, executors (a sequence, Dask), shots
and stopping."""
