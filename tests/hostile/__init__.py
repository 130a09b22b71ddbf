"""Hostile input, full disks and racing writers: the `crawler` command as a subprocess, fed what it should refuse.

Every case runs `python -m crawler.cli ...` (MUJOCO_GL=egl, CRAWLER_CACHE_DIR the test session's cache) with a
timeout, and expects exit code 2 (130 / 143 when it was sent SIGINT / SIGTERM, 0 where the case says so), at
most 3 non-empty lines on stderr, never a "Traceback", and a run folder's previous checkpoint byte-identical.
One small base run is trained per worker (conftest.py); a case that changes a run folder works on a copy of it.
The cases live in one file per section, so pytest-xdist's workers share them; `commands.py` runs the command.

The 169 cases, by section (what is hostile) and file:

- A (46) `test_checkpoints.py` checkpoint metadata and arrays that lie: 23 rewritten checkpoints ×
  (`train --resume`, `replay`), 7 of them values that pass the schema (NaN counters, 1e308 values, negative or
  overflowing counts, no legal action, a 1e100 RNG state, 100k-deep JSON), 3 a history chunk that does not fit (an
  unaligned or negative start, a NaN sum).
- B (34) `test_configs.py` config.json that lies: 12 documents under `train --resume`, 8 of them also under
  `replay`, and 14 damaged files given to `train --config` (a lying `effective` among them).
- C (10) `test_sizes.py` sizes that cannot be allocated or run: decisions, eval warm-up / decisions, walk length,
  bucket counts, a 2.5e11-step decision, 1e12 demo cycles.
- D (4) `test_sizes.py` hyperparameters whose products overflow float64.
- E (4) `test_signals.py` SIGINT / SIGTERM while the process is deep in one long call (an evaluation, the oracle's
  walk, workers).
- F (26) `test_models.py` broken or stiff MJCF models (13 files, a 1e-9 s timestep and a 200,000-fold replicate
  among them) × (`train`, `bench`).
- G (12) `test_disk.py` a read-only run folder, a file-size limit (a full disk) on checkpoint / recording / video
  writes, a damaged oracle cache (7 kinds, must re-solve: exit 0), an orphan temporary checkpoint (exit 0, removed).
- H (8) `test_races.py` two writers on one run folder: 5 races of two new runs, 3 races of two resumes; one wins,
  one exits 2.
- I (8) `test_inputs.py` empty strings for names and paths, and an existing system folder as an output folder.
- J (12) `test_inputs.py` `transfer` of what is no run (no folder, no config.json, a junk checkpoint, a study
  without finished cells), scales that are no positive numbers or no list, and output folders it cannot make.
- review (5) `test_review.py` found by a reviewer: a planted `.lock` symlink, replay bounds and output folder,
  `--jobs 100000`, a config that disagrees with its checkpoint, SIGTERM to a serial compare.
- gait search (3) `test_gait_search.py` a damaged or foreign `gait_search.json` under `--resume` and `--replay`
  (refused, the file kept), SIGINT during a search (exit 130, finished restarts kept, `--resume` finishes it).
"""
