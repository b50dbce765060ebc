"""The closed loop (layer 4, above the policies): one episode of the AV among recorded traffic.

``episode`` holds the loop itself (``Episode``, ``run_episode``, the per-process ``World``);
``manoeuvre`` the AV's lane-change state machine; ``entry`` the start, the treadmill's
re-entries and the AV's SUMO vehicle; ``monitor`` the collision of record; ``recorder`` the
explanations and collision traces; ``protocol`` the evaluation protocols' parameters.
"""
