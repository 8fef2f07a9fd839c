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


def test_the_plugin_authors_names_are_frozen():
    from stella_bench import plugins

    assert sorted(plugins.__all__) == sorted(
        [
            "CLUSTER_COLUMNS",
            "INPUTS",
            "TRACK_COLUMNS",
            "Detector",
            "EventStream",
            "Filter",
            "Pipeline",
            "Range",
            "SequenceInput",
            "Tracker",
            "check_fields",
            "empty_table",
            "measurements",
            "param",
        ]
    )
    assert all(hasattr(plugins, name) for name in plugins.__all__)


def test_the_conformance_kits_names_are_frozen():
    from stella_bench import testing

    assert sorted(testing.__all__) == sorted(
        [
            "check_detector",
            "check_filter",
            "check_pipeline",
            "check_sharing",
            "check_tracker",
            "ideal_events",
            "line_scene",
            "noise_events",
            "spot_events",
            "spot_sequence",
            "uniform_tracks",
        ]
    )
    assert all(hasattr(testing, name) for name in testing.__all__)


def test_the_bases_declare_the_optional_hooks_with_their_defaults():
    from dataclasses import dataclass

    from stella_bench.plugins import CLUSTER_COLUMNS, Detector, Filter, Pipeline, Tracker, empty_table

    @dataclass(frozen=True)
    class NoParams:
        pass

    class Plain(Detector):
        name = "plain"
        Params = NoParams

        def _detect(self, events):
            return empty_table(CLUSTER_COLUMNS)

    for base in (Plain, Tracker, Filter, Pipeline):
        assert base.unavailable_reason() is None
        assert base.cross_cpu_rtol == 0.0
    assert Plain().fingerprint() is None
    assert Plain.corrects_lead is False and Plain.train is None
    assert Tracker.shared_tables == () and Pipeline.inputs == ("events",)
