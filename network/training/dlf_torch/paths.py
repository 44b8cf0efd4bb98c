"""Where data sets and training runs live.

Nothing the trainer reads or writes belongs in the repository: the synthetic splits, run
folders and their checkpoints all live under one cache folder, `$DLF_CACHE`, by default
/work/cache (prepare_data.sh uses the same variable and default). Every default path of the
training scripts is built by cache_path().
"""

import os

DEFAULT_CACHE = "/work/cache"


def cache_root():
    """The cache folder: $DLF_CACHE when it is set and not empty, else DEFAULT_CACHE."""
    return os.environ.get("DLF_CACHE") or DEFAULT_CACHE


def cache_path(*parts):
    """A path inside the cache folder, e.g. cache_path("dlf-synth", "train")."""
    return os.path.join(cache_root(), *parts)
