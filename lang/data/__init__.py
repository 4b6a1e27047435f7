"""Instruction sets shipped with the package (data only; read them through lang.instructions).

- ``train.json``: ``{task name: [phrasing, ...]}``, 28-33 phrasings per task (1019). The only
  task text used to fine-tune the encoder, fit the K-Means router and calibrate its gate.
- ``test.json``: same format, at least 3 phrasings per task, disjoint from train after case and
  whitespace normalisation. Held out: used for reporting only, never to fit or tune anything.
- ``ood.json``: ``[sentence, ...]``, out-of-domain probes ("make me a sandwich"); used only to
  report how many unrelated instructions the router rejects.
- ``ood_train.json``: 273 unrelated sentences that calibrate the unknown-instruction gate
  (train-side data): 40 plain strings of the first set (some close to the desk's words: "turn on
  the television", "stack the plates in the cupboard"), then ``{"text": sentence, "kind": kind}``
  objects of six kinds (household tasks, questions, chit-chat, near misses such as "open the
  window", gibberish, objects not on the desk), written apart from the train set. Disjoint from
  ``ood.json`` and ``ood_heldout.json``.
- ``dev_independent.json`` (was ``test_independent.json``): ``{task: [phrasing, ...]}``, 185 phrasings
  written by someone who saw only the task list and the task descriptions, never ``train.json``.
  It is a development set now, not a held-out one: its misses chose new train phrasings, 20 of
  its sentences were dropped from train, and the gate's rule changed after its rates were seen.
- ``test_fresh.json``: ``{"about", "tasks": {task: [{"text", "typos"}, ...]}}``, 166 phrasings
  written (issue 61) by a helper that saw only the task list and descriptions, about half with
  typing errors as typed (``typos``: its count). Fixed before any router scored it; held out and
  used for no choice (``lang.instructions.load_fresh``).
- The mistyped held-out sets are not files: ``lang.typos.corrupted_set`` makes them from
  ``test.json`` and ``dev_independent.json`` (seed 0; six kinds, 1-3 errors per phrasing), the
  same on every machine (a test pins their fingerprint). Cross-validation on train corrupts the
  held-out folds with seed 1000 + fold, never seed 0.
- ``ood_heldout.json``: ``[{"text", "kind"}, ...]``, 201 unrelated sentences of the same six kinds,
  written apart from the calibration sentences, for the gate's false-accept rate on sentences it was not calibrated on.
  Reporting only.

Task names are the 34 of ``sim/tasks.py`` (kept in sync by a test, not by an import).
"""
