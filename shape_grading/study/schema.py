"""The judgment database's tables, and the scripts that bring an older file up to date.

Tables (schema version 5, kept in ``meta.schema_version``):

- ``subjects(id, label, simulated, age_band, gender, created, consent_at, completion_code)`` —
  ``consent_at``: when the subject accepted the study's consent text (NULL: none was asked);
  ``completion_code``: the code shown when the subject's sessions are complete.
- ``sessions(id, subject_id, object, stimuli, rounds, seed, render, created, status, accepted,
  source, source_error, design)`` — ``stimuli`` is a JSON list of mesh names; ``status`` is
  ``active``, ``complete`` (all rounds judged) or ``imported`` (final points read from a
  published file; no pairwise judgments); ``accepted`` / ``source`` / ``source_error`` hold an
  imported file's screening flag (1 = T, 0 = F), file name and raw error token, NULL for played
  sessions; ``design`` (schema 3) names the pair design (:mod:`.designs`, ``swiss`` for older
  files).
- ``judgments(id, session_id, round, position, mesh_a, mesh_b, winner, created, response_ms,
  client_response_ms)`` — ``position`` is the 0-based order of recording within the session;
  ``response_ms`` is the response time screening uses: for a judgment made through the study
  server, the time the server measured from sending the pair to receiving the answer (schema
  5; older files hold the page's own figure there); ``client_response_ms`` the time the page
  reported (from drawing the pair to the choice), kept beside it.
- ``imported_points(session_id, position, mesh, points)`` — final points of imported sessions,
  ``position`` keeping the file's key order.
- ``participants(subject_id, platform, participant_key, fields, created, secret_sha256)`` — a
  subject who came from a recruiting platform: ``fields`` is the JSON of the platform's URL
  fields as received (the only place raw platform IDs are kept; a returning participant must
  bring the same ones), ``participant_key`` the keyed hash (HMAC-SHA256 with the file's own
  random ``meta.participant_secret``) of platform and participant ID that finds a returning
  participant and stands in for the ID in the subject's label (``{platform}-{first 16 hex
  digits}``), so exports never carry the raw ID; ``secret_sha256`` the SHA-256 of the resume
  secret given to a participant of the generic platform (NULL for the others).
- ``catch_trials(id, session_id, position, mesh, reference_left, winner, correct, created,
  response_ms, client_response_ms)`` — a catch pair (the reference against a strongly distorted
  mesh) shown after ``position`` judgments of the session; ``correct`` is 1 when the reference
  was picked; the response times as in ``judgments``. Never part of the tournament.
- ``study_tokens(token_sha256, subject_id, created, last_used)`` — the study server's subject
  tokens, by their SHA-256 only.
- ``stimulus_ids(public_id, role, name)`` — the opaque identifier under which the study page
  fetches each mesh: ``role`` ``distorted`` (``name`` a distorted mesh) or ``reference`` (the
  object ``name``'s reference shown as a candidate of a catch pair). Random, made once per file.

Times are ISO 8601 strings (UTC with offset for new rows; imported sessions keep the file's
local date and time, without offset). Response times are in milliseconds.
"""
from __future__ import annotations

SCHEMA_VERSION = 5

# Version 1: the first layout (no demographics, render, rounds, positions or imports).
SCHEMA_V1 = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE subjects (
    id INTEGER PRIMARY KEY,
    label TEXT,
    simulated INTEGER NOT NULL DEFAULT 0 CHECK (simulated IN (0, 1)),
    created TEXT NOT NULL
);
CREATE TABLE sessions (
    id INTEGER PRIMARY KEY,
    subject_id INTEGER NOT NULL REFERENCES subjects(id),
    object TEXT NOT NULL,
    stimuli TEXT NOT NULL,
    seed INTEGER,
    created TEXT NOT NULL,
    status TEXT NOT NULL
);
CREATE TABLE judgments (
    id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    round INTEGER NOT NULL,
    mesh_a TEXT NOT NULL,
    mesh_b TEXT NOT NULL,
    winner TEXT NOT NULL,
    created TEXT NOT NULL,
    response_ms REAL
);
CREATE INDEX judgments_session ON judgments(session_id);
INSERT INTO meta VALUES ('schema_version', '1');
"""

# Version 1 -> 2: demographics, render, rounds, recording positions, imported sessions.
_UPGRADE_1_TO_2 = """
ALTER TABLE subjects ADD COLUMN age_band TEXT;
ALTER TABLE subjects ADD COLUMN gender TEXT;
ALTER TABLE sessions ADD COLUMN rounds INTEGER NOT NULL DEFAULT 6;
ALTER TABLE sessions ADD COLUMN render TEXT NOT NULL DEFAULT 'diffuse';
ALTER TABLE sessions ADD COLUMN accepted INTEGER;
ALTER TABLE sessions ADD COLUMN source TEXT;
ALTER TABLE sessions ADD COLUMN source_error TEXT;
ALTER TABLE judgments ADD COLUMN position INTEGER;
UPDATE judgments SET position = (
    SELECT COUNT(*) FROM judgments AS earlier
    WHERE earlier.session_id = judgments.session_id AND earlier.id < judgments.id);
CREATE UNIQUE INDEX judgments_position ON judgments(session_id, position);
CREATE TABLE imported_points (
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    position INTEGER NOT NULL,
    mesh TEXT NOT NULL,
    points INTEGER NOT NULL,
    PRIMARY KEY (session_id, position)
);
CREATE INDEX sessions_object ON sessions(object);
UPDATE meta SET value = '2' WHERE key = 'schema_version';
"""

# Version 2 -> 3: the pair design of each session (sessions before it are Swiss).
_UPGRADE_2_TO_3 = """
ALTER TABLE sessions ADD COLUMN design TEXT NOT NULL DEFAULT 'swiss';
UPDATE meta SET value = '3' WHERE key = 'schema_version';
"""

# Version 3 -> 4: consent and completion codes, platform participants, catch trials; the indexes
# the server's per-subject reads and the live progress use. The participant secret is written
# by JudgmentStore._upgrade (random per file).
_UPGRADE_3_TO_4 = """
ALTER TABLE subjects ADD COLUMN consent_at TEXT;
ALTER TABLE subjects ADD COLUMN completion_code TEXT;
CREATE TABLE participants (
    subject_id INTEGER PRIMARY KEY REFERENCES subjects(id),
    platform TEXT NOT NULL,
    participant_key TEXT NOT NULL,
    fields TEXT NOT NULL,
    created TEXT NOT NULL,
    UNIQUE (platform, participant_key)
);
CREATE TABLE catch_trials (
    id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    position INTEGER NOT NULL,
    mesh TEXT NOT NULL,
    reference_left INTEGER NOT NULL,
    winner TEXT NOT NULL,
    correct INTEGER NOT NULL CHECK (correct IN (0, 1)),
    created TEXT NOT NULL,
    response_ms REAL,
    UNIQUE (session_id, position)
);
CREATE INDEX sessions_subject ON sessions(subject_id);
CREATE INDEX judgments_created ON judgments(created);
UPDATE meta SET value = '4' WHERE key = 'schema_version';
"""

# Version 4 -> 5: what the study server keeps: subject tokens (a server of version 4 created
# this table itself, hence IF NOT EXISTS) with their last use, the opaque identifiers under
# which the page fetches the meshes, response times measured by the server beside the page's
# own, and the resume secret of a participant of the generic platform.
_UPGRADE_4_TO_5 = """
CREATE TABLE IF NOT EXISTS study_tokens (
    token_sha256 TEXT PRIMARY KEY,
    subject_id INTEGER NOT NULL REFERENCES subjects(id),
    created TEXT NOT NULL
);
ALTER TABLE study_tokens ADD COLUMN last_used TEXT;
UPDATE study_tokens SET last_used = created;
CREATE INDEX study_tokens_subject ON study_tokens(subject_id);
CREATE TABLE stimulus_ids (
    public_id TEXT PRIMARY KEY,
    role TEXT NOT NULL CHECK (role IN ('distorted', 'reference')),
    name TEXT NOT NULL,
    UNIQUE (role, name)
);
ALTER TABLE judgments ADD COLUMN client_response_ms REAL;
ALTER TABLE catch_trials ADD COLUMN client_response_ms REAL;
ALTER TABLE participants ADD COLUMN secret_sha256 TEXT;
UPDATE meta SET value = '5' WHERE key = 'schema_version';
"""

# from-version -> script bringing the file to from-version + 1
UPGRADES = {1: _UPGRADE_1_TO_2, 2: _UPGRADE_2_TO_3, 3: _UPGRADE_3_TO_4, 4: _UPGRADE_4_TO_5}


def statements(script: str) -> list[str]:
    """The SQL statements of a script (none of them holds a semicolon of its own)."""
    return [s.strip() for s in script.split(";") if s.strip()]
