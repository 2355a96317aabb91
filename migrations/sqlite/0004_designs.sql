-- Experiment designs that respect a shared fleet. `unit` may now be `switchback`: the whole
-- fleet runs one arm per window of `window_s` seconds of its clock, the first `burn_in_s` of
-- every window not analysed. `planned_units` is the fixed horizon of switchback and fleet
-- experiments (units per arm); `allow_interference` (0/1) is the override robot and request
-- experiments are created with.
ALTER TABLE experiments ADD COLUMN window_s REAL;
ALTER TABLE experiments ADD COLUMN burn_in_s REAL;
ALTER TABLE experiments ADD COLUMN planned_units BIGINT;
ALTER TABLE experiments ADD COLUMN allow_interference BIGINT NOT NULL DEFAULT 0;
-- Experiments created before designs had no override to give: theirs is implied.
UPDATE experiments SET allow_interference = 1 WHERE unit IN ('robot', 'request');

-- What the analysis at the unit of randomisation needs on every decision: the request's fleet
-- id and clock (`time_s`, seconds), the switchback window it fell in, and whether it is
-- analysed (1) or lies in a window's burn-in (0).
ALTER TABLE decisions ADD COLUMN fleet TEXT;
ALTER TABLE decisions ADD COLUMN time_s REAL;
ALTER TABLE decisions ADD COLUMN window_index BIGINT;
ALTER TABLE decisions ADD COLUMN analysed BIGINT NOT NULL DEFAULT 1;
