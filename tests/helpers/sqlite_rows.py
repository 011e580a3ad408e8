"""A SQLite file's contents read with plain sqlite3, independent of the judgment store: tests
compare it before and after a refused write to show that nothing changed."""
import sqlite3


def dump(path):
    """Every row of every table: table name → rows in rowid order."""
    con = sqlite3.connect(path)
    tables = [r[0] for r in con.execute(
        "SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]
    out = {t: con.execute(f"SELECT * FROM {t} ORDER BY rowid").fetchall() for t in tables}
    con.close()
    return out
