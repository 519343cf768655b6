"""The paper's Section III experiments: DR comparison (Table II), reward curves (Figs. 4, 5), jump ladder (Tab. IV)."""
