"""The Foxglove layout shipped as ``deploy/foxglove/arena-layout.json`` (``arena foxglove --write-layout``),
built with the SDK's layout types from the topics the node serves: a 3D panel in ``map`` (world, robots,
scans, goals, trajectories), the camera, the trial state and a plot of the distance to the goal. A trial's MCAP
export uses the same names where it holds the same thing (``/NS/goal_pose``, ``/NS/scan``), and the layout also
shows its stored trajectory (``/NS/trajectory/tracker``), so it serves replays too."""

from __future__ import annotations

import foxglove.layouts as fl

from viewer import topics

CAMERA = topics.camera_topic("camera/image_raw/compressed")


def build(namespaces: list[str]) -> fl.Layout:
    robot_topics: dict[str, fl.BaseRendererTopicSettings] = {topics.WORLD: fl.BaseRendererSceneUpdateTopicSettings(visible=True)}
    for ns in namespaces:
        t = lambda name: topics.robot_topic(ns, name)  # noqa: E731, B023
        robot_topics |= {t("scan"): fl.BaseRendererLaserScanTopicSettings(visible=True, point_size=4),
                         t("goal_pose"): fl.BaseRendererPoseTopicSettings(visible=True),
                         t("tracked_pose"): fl.BaseRendererPoseTopicSettings(visible=True),
                         t("trajectory"): fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                         t(topics.REPLAY_TRAJECTORY): fl.BaseRendererPoseTopicSettings(visible=True, type="axis",
                                                                                      axis_scale=0.05)}
    three_d = fl.ThreeDeePanel(title="arena (map)", config=fl.ThreeDeeConfig(
        follow_tf=topics.MAP, fixed_frame=topics.MAP, follow_mode="follow-none", topics=robot_topics,
        camera_state=fl.ThreeDeeCameraState(perspective=False, distance=6.0, phi=0.0, theta_offset=0.0)))
    image = fl.ImagePanel(title="overhead camera", config=fl.ImageConfig(image_mode=fl.ImageModeConfig(image_topic=CAMERA)))
    first = topics.robot_topic(namespaces[0], "trial_state") if namespaces else topics.TRIAL_EVENTS
    state = fl.RawMessagesPanel(title="trial state", config=fl.RawMessagesConfig(topic_path=first))
    plot = fl.PlotPanel(title="distance to goal (m)", config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f"{topics.robot_topic(ns, 'trial_state')}.distance_to_goal", label=ns or "/")
               for ns in namespaces], min_y_value=0))
    right = fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=1, content=image),
                                                         fl.SplitItem(proportion=1, content=state),
                                                         fl.SplitItem(proportion=1, content=plot)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[fl.SplitItem(proportion=2, content=three_d),
                                                                       fl.SplitItem(proportion=1, content=right)]))


def layout_json(namespaces: list[str]) -> str:
    """The layout as the file Foxglove imports (Layouts > Import from file)."""
    import json

    return json.dumps(json.loads(build(namespaces).to_json()), indent=2) + "\n"
