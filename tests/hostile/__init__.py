"""Hostile input, full disks and racing writers: the `crawler` command as a subprocess, fed what it should refuse.

Every case runs `python -m crawler.cli ...` (MUJOCO_GL=egl, CRAWLER_CACHE_DIR the test session's cache) with a
timeout, and expects exit code 2 (130 / 143 when it was sent SIGINT / SIGTERM, 0 where the case says so), at
most 3 non-empty lines on stderr, never a "Traceback", and a run folder's previous checkpoint byte-identical.
One small base run is trained per worker (conftest.py); a case that changes a run folder works on a copy of it.
The cases live in one file per section, so pytest-xdist's workers share them; `commands.py` runs the command.

The cases, by section (what is hostile) and file:

- A (61) `test_checkpoints.py` checkpoint metadata and arrays that lie: 28 rewritten checkpoints ×
  (`train --resume`, `replay`), 7 of them values that pass the schema (NaN counters, 1e308 values, negative or
  overflowing counts, no legal action, a 1e100 RNG state, 100k-deep JSON), 3 a history chunk that does not fit (an
  unaligned or negative start, a NaN sum), 5 metadata that does not fit what it implies (an earlier reward with
  no earlier chunk, negative env counters, evaluation rows missing or out of place); a feature matrix of another
  feature set (× 2); a missing last evaluation, run on resume (exit 0); an edited model file (refused, then
  `--force`d with one warning); a folder from before model digests (exit 0).
- B (34) `test_configs.py` config.json that lies: 12 documents under `train --resume`, 8 of them also under
  `replay`, and 14 damaged files given to `train --config` (a lying `effective` among them).
- C (21) `test_sizes.py` sizes that cannot be allocated or run: decisions, eval warm-up / decisions, walk length,
  bucket counts, a 2.5e11-step decision, 1e12 demo cycles, search's 1e30 learning decisions, feature matrices and
  sets, sweep grids of 1e9 configurations and 1e8 cells, a 2,000-configuration grid checked in seconds, and
  bench's `--sweep`, `--rounds`, `--seeds` and `--jobs`.
- D (4) `test_sizes.py` hyperparameters whose products overflow float64.
- E (25) `test_signals.py` SIGINT / SIGTERM while the process is deep in one long call (an evaluation, the oracle's
  walk, workers: 4), and while it is still starting (train, optimal and sweep × SIGINT, SIGTERM × 0–1 s after the
  stop handling is armed: 12, the later moments slow; a plain `import crawler` leaves a program's handling
  alone: 1; which processes arm it: 8).
- F (28) `test_models.py` broken or stiff MJCF models (13 files, a 1e-9 s timestep and a 200,000-fold replicate
  among them) × (`train`, `bench`), and an arena too small for the model (`<size memory="2K"/>`) × the same.
- G (23) `test_disk.py` a read-only run folder, a file-size limit (a full disk) on checkpoint / recording / video
  writes, a damaged oracle cache (7 kinds, must re-solve: exit 0), an orphan temporary checkpoint (exit 0, removed),
  a full disk on a sweep's report (its table kept) and on a replay's recording, 4 planted symlinks (replay.rrd,
  recording-from-N.rrd, metrics.csv, config.json: replaced, exit 0), 5 names over 255 bytes.
- H (8) `test_races.py` two writers on one run folder: 5 races of two new runs, 3 races of two resumes; one wins,
  one exits 2.
- I (8) `test_inputs.py` empty strings for names and paths, and an existing system folder as an output folder.
- J (12) `test_inputs.py` `transfer` of what is no run (no folder, no config.json, a junk checkpoint, a study
  without finished cells), scales that are no positive numbers or no list, and output folders it cannot make.
- K (30) `test_files.py` files a user names, and tables that readers never write: a FIFO and /dev/zero as a
  config, grid file, candidates file and MJCF model, a FIFO include, a FIFO table (compare) and a /dev/zero
  table (transfer); a model too large only through its includes; 5,000-deep TOML and JSON (3 files, and a
  table's curve under compare and transfer); partial and unterminated last rows, each under reader and writer;
  UTF-16 and read-only tables under both; a symlinked table; rows over the CSV field limit (one case slow); a
  row or a table over the table's limit; includes of includes hashed.
- J (7, cont.) `test_processes.py` processes left behind: a kill -9 of a sweep leaves no pool worker (and the
  fallback watch on its own); Ray addresses that are no Ray (an HTTP server, a silent port, nothing listening,
  a bad `RAY_ADDRESS`: one line within 5 s); a kill -9 of a local-Ray sweep leaves no Ray process.
- cache (6) `test_cache.py` oracle-cache entries with a field missing or lying (each solved again, one warning
  naming the file).
- review (5) `test_review.py` found by a reviewer: a planted `.lock` symlink, replay bounds and output folder,
  `--jobs 100000`, a config that disagrees with its checkpoint, SIGTERM to a serial compare.
- gait search (33) `test_gait_search.py` a damaged or foreign `gait_search.json` under `--resume` and `--replay`
  (refused, the file kept), SIGINT during a search (exit 130, finished restarts kept, `--resume` finishes it),
  folder names over 255 bytes (× `--output`, `--resume`, `--replay`), a bad angle range (no folder left behind);
  12 fields out of range (a negative or over-budget evaluation count, a NaN, short or ±1e300 point, a ±1e300
  offset, `window_speeds = "abc"`, `best_restart = 99`, a result without its restarts, or whose evaluations or
  speed are not its restarts', negative seconds) × (`--resume`, `--replay`), 4 of them in the quick tier; an
  intact finished state resumes and replays.
- third round (56) `test_third_round.py` (issue 34), by class: writers (`replay --output` / `--video` to
  /dev/full, a report printed to a full stdout, each of `crawler.atomic`'s writers given a device or a FIFO:
  refused, the device left a device); real-number bounds (5 subnormal positive hyperparameters); stored figures
  against what they imply (a cached yardstick ×10 or negative: solved again, one warning; a checkpoint's
  optimal_speed negative or 50 m, or above the cached yardstick; a linucb `inverse_gram` negated, lopsided or
  indefinite); silent flags (bench's `--variants` alone, two measurements at once; 9 render modes × envs at
  `gym.make`; two different rows of one study cell, and two identical ones); two SIGINTs to compare (one line,
  exit 130; 4 gaps). 33 in the quick tier, the rest (the same classes again, and the SIGINT gaps) slow.
- J (+1) `test_processes.py` a Ray address that answers gRPC's hello and swallows every request: refused within
  10 s. `test_ray_cluster.py` (1, slow, ~50 s): a head and a worker node started here lose the worker's raylet
  mid-sweep; every cell once, a local run's numbers.
"""
