"""Study stage: people and their judgments.

``tournament`` pairs the meshes of an object round by round (Swiss system); ``store`` keeps
subjects, sessions and judgments in SQLite (``schema``: its tables); ``scores`` turns completed
sessions into per-mesh human scores (screening, bootstrap intervals); ``simulate`` plays sessions
with simulated observers; ``subjects`` moves sessions in and out of the published per-subject
files; ``serve`` is the command of the browser study, ``server`` its FastAPI application. May
import the dataset stage, the shared helpers and the libraries — never the benchmark or
comparison stages.
"""
