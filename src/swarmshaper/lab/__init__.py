"""The lab bridge (Section 5.7.2's set-up): overhead-camera poses, and a synthetic camera.

``config``  ``LAB.toml`` (camera, markers, calibration, tracking);
``poses``   ArUco detection, the pixel -> world homography, pose tracking;
``render``  the emulator's camera: frames with the markers drawn on them;
``protocol`` the 50-byte authenticated wheel-command message and the robot side;
``keyfile`` the link's key (``[link] key_file``);
``link``    the computer side over UDP, and emulated robot endpoints;
``emulator`` emulated robots (two-wheeled model, latency, dead zone) and camera;
``run``     ``lab run``: the lab as the engine's plant.
"""
