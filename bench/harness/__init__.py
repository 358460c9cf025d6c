"""svrbench.bench.harness: config -> tasks -> executors -> records (names load lazily)."""

from svrbench.bench.core._lazy import lazy_exports

__all__ = ["RunConfig", "MethodSpec", "load_config", "parse_config", "parse_methods", "Runner", "Record",
           "RunInfo", "ReconstructionInfo", "record_path", "InlineExecutor", "LocalProcessExecutor", "Executor",
           "open_store"]
_WHERE = {"RunConfig": "config", "MethodSpec": "config", "load_config": "config", "parse_config": "config",
          "parse_methods": "config", "Runner": "runner", "Record": "records", "RunInfo": "records",
          "ReconstructionInfo": "records", "record_path": "records", "InlineExecutor": "executors",
          "LocalProcessExecutor": "executors", "Executor": "executors", "open_store": "store"}
__getattr__, __dir__ = lazy_exports(__name__, {n: "svrbench.bench.harness." + m for n, m in _WHERE.items()})
