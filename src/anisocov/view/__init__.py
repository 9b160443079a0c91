"""What a person looks at: the paper's figures (Figs. 2, 4, 5, 6) and their drawing
helpers, the animation, the browser replay of a run, the sweep and compare pages, the figures
of a compare, and the output worker that writes and draws a run's files while it simulates.

- `drawing`: the shared drawing vocabulary (the off-screen figure, the map, the agents, their
  paths, seconds of a time axis), public so that every figure module imports it by name;
- `run_figures` (Figs. 6a, 6b, trajectories, the priority map, `save_figures`), `montage`
  (Fig. 5), `model_figures` (Figs. 2 and 4), `animation` (the animated Fig. 5),
  `compare_plots` (the figures of `anisocov compare`);
- the replay: `frame_store` (the frames of `run --view`), `replay_size` (the page's size
  plan), `replay_state` (what the page shows, NumPy only), `replay` (the Bokeh page);
  `sweep_page` draws the page of a sweep or compare from the data the study layer builds;
  `pages` holds what every page shares;
- `mcap_export` (`anisocov export`: a run as an MCAP log for Foxglove and Rerun) and
  `mcap_scene` (its Foxglove scene, grid and image messages);
- `render`: the output worker of `anisocov run`.

Layer: above `sim`. It may import `sim` (results and records), `policies`, `world`, `io`,
`config`, `model` and `kernels`; never `study` (a page is given its data by the study layer)
or the command line.
"""
