function mpc = wscc9_matpower
%WSCC9_MATPOWER  WSCC 3-machine 9-bus system in MATPOWER version 2 format.
%   Written for gsc-tuner's tests from simcore's built-in wscc9 data (Anderson-Fouad
%   values), with the buses numbered as in MATPOWER's case9:
%   generators at 1, 2, 3; loads at 5, 7, 9; generator 2 feeds bus 8, generator 3 bus 6.
%   Built-in (Anderson-Fouad) -> this file: 1->1 2->2 3->3 4->4 5->9 6->5 7->8 8->7 9->6.

%% MATPOWER Case Format : Version 2
mpc.version = '2';

%%-----  Power Flow Data  -----%%
%% system MVA base
mpc.baseMVA = 100;

%% bus data
%	bus_i	type	Pd	Qd	Gs	Bs	area	Vm	Va	baseKV	zone	Vmax	Vmin
mpc.bus = [
	1	3	0	0	0	0	1	1.04	0	16.5	1	1.1	0.9;
	2	2	0	0	0	0	1	1.025	0	18	1	1.1	0.9;
	3	2	0	0	0	0	1	1.025	0	13.8	1	1.1	0.9;
	4	1	0	0	0	0	1	1	0	230	1	1.1	0.9;
	5	1	90	30	0	0	1	1	0	230	1	1.1	0.9
	6	1	0	0	0	0	1	1	0	230	1	1.1	0.9
	7	1	100	35	0	0	1	1	0	230	1	1.1	0.9;
	8	1	0	0	0	0	1	1	0	230	1	1.1	0.9; 9	1	125	50	0	0	1	1	0	230	1	1.1	0.9;
];

%% generator data
%	bus	Pg	Qg	Qmax	Qmin	Vg	mBase	status	Pmax	Pmin
mpc.gen = [
	1	71.6	0	300	-300	1.04	247.5	1	250	10;
	2	163	0	300	-300	1.025	192	1	300	10;
	3	85	0	300	-300	1.025	128	1	270	10;
	3	20	0	300	-300	1.025	128	0	270	10;  % out of service: left out
];

%% branch data
%	fbus	tbus	r	x	b	rateA	rateB	rateC	ratio	angle	status	angmin	angmax
mpc.branch = [
	1	4	0	0.0576	0	250	250	250	1	0	1	-360	360;
	4	5	0.017	0.092	0.158	250	250	250	0	0	1	-360	360;
	5	6	0.039	0.17	0.358	150	150	150	0	0	1	-360	360;
	3	6	0	0.0586	0	300	300	300	1	0	1	-360	360;
	6	7	0.0119	0.1008	0.209	150	150	150	0	0	1	-360	360;
	7	8	0.0085	0.072	0.149	250	250	250	0	0	1	-360	360;
	8	2	0	0.0625	0	250	250	250	1	0	1	-360	360;
	8	9	0.032	0.161	0.306	250	250	250	0	0	1	-360	360;
	9	4	0.01	0.085	0.176	250	250	250	0	0	1	-360	360;
	9	5	0.05	0.2	0.1	250	250	250	0	0	0	-360	360;  % out of service
];

%%-----  OPF Data  -----%%
%% generator cost data
%	2	startup	shutdown	n	c(n-1)	...	c0
mpc.gencost = [
	2	1500	0	3	0.11	5	150;
	2	2000	0	3	0.085	1.2	600;
	2	3000	0	3	0.1225	1	335;
	2	3000	0	3	0.1225	1	335;
];
