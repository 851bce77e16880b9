"""Controllers: motion generation, admittance teaching, stiffness control, safety."""
