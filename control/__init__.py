"""forgepath.control: controllers, and the simulated cell that proves them.

    hybrid/       the QP-resolved hybrid position/force controller: tasks, limits and gains
                  (CasADi), the QP, the C step (controller_c/, the one implementation) and
                  its Python binding (controller.py: HybridController, make_hybrid)
    baselines/    joint PID and computed torque, the controllers to compare with
    cell/         the MuJoCo forging cell: scene, motors, wrist F/T sensor, measurements
    simulation/   the closed loop: reference, loop, log, metrics, video
    faults/       injected faults (surfaces, sensors, payload, delay, obstacles)
    export_c/     the controller as self-contained C for a real-time target
    registry.py   controllers by name ("hybrid", "pid", "ctc", or your own)

control uses robots and planning, never the face (forgepath.scenario, the API, the CLI).
"""
