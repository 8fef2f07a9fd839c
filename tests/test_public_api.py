"""The top-level names are the public API: adding or removing one is a decision, not an accident."""

import stella_bench


def test_top_level_names_are_frozen():
    assert sorted(stella_bench.__all__) == sorted(
        [
            "CLUSTER_COLUMNS",
            "GROUND_TRUTH_COLUMNS",
            "SPLITS",
            "TRACK_COLUMNS",
            "DataFileError",
            "Dataset",
            "Detector",
            "EventStream",
            "Manifest",
            "Pipeline",
            "SequenceEntry",
            "SequenceFile",
            "SequenceInput",
            "Tracker",
            "__version__",
            "open_dataset",
            "open_sequence",
            "param",
            "sequence_entry",
            "validate_clusters",
            "validate_ground_truth",
            "validate_tracks",
            "verify_dataset",
            "write_manifest",
            "write_sequence",
        ]
    )
    assert all(hasattr(stella_bench, name) for name in stella_bench.__all__)


def test_version_matches_the_installed_distribution():
    from importlib.metadata import version

    assert version("stella-bench") == stella_bench.__version__


def test_metrics_names_are_frozen():
    from stella_bench import metrics

    assert sorted(metrics.__all__) == sorted(
        [
            "METRICS",
            "METRIC_SPECS",
            "MetricSpec",
            "SequenceScores",
            "TruthOnGrid",
            "evaluate",
            "pool",
            "truth_on_grid",
            "truth_on_grid_parts",  # 0.3.0: a ground truth put on the grid part by part (the runner)
        ]
    )


def test_generators_names_are_frozen():
    from stella_bench import generators

    assert sorted(generators.__all__) == sorted(
        [
            "COMMON_PARAMS",
            "CameraStage",
            "GroundTruthParts",  # on purpose: generate_sequence's truth_rows_per_part returns it
            "PRESETS",
            "PixelArray",
            "Preset",
            "ReadoutStage",
            "RouteStage",
            "SceneStage",
            "SensorConfig",
            "SensorStage",
            "catalogue",
            "frames_to_events",
            "generate_dataset",
            "generate_sequence",
            "resolve_params",
            "sequence_seed",
            "stage",
        ]
    )
