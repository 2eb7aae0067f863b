"""Lab mode (issue 24): a physical robot, an operator console and feedback buttons on the same
step loop, learner and records as the browser study.

protocol.py   the robot bridge's messages (docs/lab.md: WebSocket, at-most-once by command id)
devices.py    per-study device tokens (the robot controller's credential; not an admin login)
outbox.py     the durable command outbox: one row per step attempt, delivered until answered
steps.py      the lab step loop: operator entry → robot command → done → presses → next entry
hub.py        the live executor connections of this process and the robot's status
bridge.py     the WebSocket endpoint /lab/ws the executor connects to
console.py    the operator console /admin/lab/{session}
robot_sim.py  `implied robot-sim`: a conforming executor that plays each command's motion clip
"""
