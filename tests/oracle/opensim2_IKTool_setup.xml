<?xml version="1.0" encoding="UTF-8"?>
<!-- An OpenSim 2.x IK setup (root <IKTool>, the trial in an IKTrialSet), written for issue #16 in
     the layout of OpenSim 2.x's example setups; two trials, so that "the first" is tested. -->
<IKTool name="subject01">
	<model_file> subject01_simbody.osim </model_file>
	<replace_force_set> false </replace_force_set>
	<force_set_files> </force_set_files>
	<results_directory> ./ </results_directory>
	<output_precision> 8 </output_precision>
	<optimizer_algorithm> ipopt </optimizer_algorithm>
	<IKTaskSet name="gait2354_IK">
		<objects>
			<IKMarkerTask name="R.ASIS">
				<apply> true </apply>
				<weight> 10 </weight>
			</IKMarkerTask>
			<IKMarkerTask name="Top.Head">
				<apply> true </apply>
				<weight> 0.1 </weight>
			</IKMarkerTask>
			<IKCoordinateTask name="subtalar_angle_r">
				<apply> true </apply>
				<weight> 1000 </weight>
				<value_type> default_value </value_type>
			</IKCoordinateTask>
		</objects>
	</IKTaskSet>
	<IKTrialSet name="">
		<objects>
			<IKTrial name="first trial">
				<marker_file> subject01_walk1.trc </marker_file>
				<coordinate_file> </coordinate_file>
				<time_range> 0.4 1.6 </time_range>
				<output_motion_file> subject01_walk1_ik.mot </output_motion_file>
				<include_markers> false </include_markers>
			</IKTrial>
			<IKTrial name="second trial">
				<marker_file> other.trc </marker_file>
				<time_range> 0 1 </time_range>
				<output_motion_file> other_ik.mot </output_motion_file>
			</IKTrial>
		</objects>
	</IKTrialSet>
</IKTool>
