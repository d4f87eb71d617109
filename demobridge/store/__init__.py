"""The project store (SQLite, stdlib ``sqlite3``): scenes, demos, runs, datasets, episodes."""

from demobridge.store.schema import SCHEMA_VERSION
from demobridge.store.store import (
    STORE_FILE,
    DatasetRow,
    RunRow,
    Store,
    StoreError,
    config_hash,
    find_store,
)

__all__ = [
    "SCHEMA_VERSION",
    "STORE_FILE",
    "DatasetRow",
    "RunRow",
    "Store",
    "StoreError",
    "config_hash",
    "find_store",
]
