"""F-16 software-in-the-loop plant: Stevens & Lewis 6-DOF with NASA TP-1538 or S&L aerodynamics."""
