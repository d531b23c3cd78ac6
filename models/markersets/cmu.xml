<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
	<!-- markerflow: the CMU Graphics Lab / Vicon 41-marker set, placed by hand on Pose2Sim's
	     Model_Pose2Sim_simple.osim (metres, body frames). Locations are first guesses from the
	     model's OpenCap markers (Markers_LSTM.xml) and anatomy; the ScaleTool's marker placer
	     moves every marker (fixed=false) onto the subject's static frame. Our own file. -->
	<MarkerSet name="cmu">
		<objects>
			<Marker name="LFHD">
				<!-- front head, above the temple -->
				<socket_parent_frame>/bodyset/head</socket_parent_frame>
				<location>0.07 0.09 -0.065</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LBHD">
				<!-- back head -->
				<socket_parent_frame>/bodyset/head</socket_parent_frame>
				<location>-0.09 0.09 -0.055</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LSHO">
				<!-- acromio-clavicular joint -->
				<socket_parent_frame>/bodyset/torso</socket_parent_frame>
				<location>-0.01 0.42 -0.16</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LUPA">
				<!-- upper arm, lateral -->
				<socket_parent_frame>/bodyset/humerus_l</socket_parent_frame>
				<location>-0.02 -0.15 -0.045</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LELB">
				<!-- lateral epicondyle of the humerus -->
				<socket_parent_frame>/bodyset/humerus_l</socket_parent_frame>
				<location>0.015 -0.28 -0.04</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LFRM">
				<!-- forearm, lateral -->
				<socket_parent_frame>/bodyset/radius_l</socket_parent_frame>
				<location>0 -0.12 -0.04</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LWRA">
				<!-- wrist bar, thumb side (radial styloid) -->
				<socket_parent_frame>/bodyset/radius_l</socket_parent_frame>
				<location>0 -0.225 -0.05</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LWRB">
				<!-- wrist bar, pinkie side (ulnar styloid) -->
				<socket_parent_frame>/bodyset/radius_l</socket_parent_frame>
				<location>-0.022 -0.225 0.022</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LFIN">
				<!-- knuckle of the middle finger -->
				<socket_parent_frame>/bodyset/hand_l</socket_parent_frame>
				<location>-0.01 -0.085 -0.005</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LFWT">
				<!-- front waist, near the ASIS -->
				<socket_parent_frame>/bodyset/pelvis</socket_parent_frame>
				<location>0.02 0.03 -0.13</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LBWT">
				<!-- back waist, near the PSIS -->
				<socket_parent_frame>/bodyset/pelvis</socket_parent_frame>
				<location>-0.15 0.04 -0.065</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LTHI">
				<!-- thigh, lateral, lower third -->
				<socket_parent_frame>/bodyset/femur_l</socket_parent_frame>
				<location>0 -0.26 -0.075</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LKNE">
				<!-- lateral femoral epicondyle -->
				<socket_parent_frame>/bodyset/femur_l</socket_parent_frame>
				<location>0.008 -0.404 -0.055</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LSHN">
				<!-- shin, lateral, lower half -->
				<socket_parent_frame>/bodyset/tibia_l</socket_parent_frame>
				<location>0.01 -0.24 -0.055</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LANK">
				<!-- lateral malleolus -->
				<socket_parent_frame>/bodyset/tibia_l</socket_parent_frame>
				<location>-0.02 -0.385 -0.053</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LHEE">
				<!-- heel, posterior calcaneus -->
				<socket_parent_frame>/bodyset/calcn_l</socket_parent_frame>
				<location>-0.03 0.035 -0</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LTOE">
				<!-- second metatarsal head -->
				<socket_parent_frame>/bodyset/calcn_l</socket_parent_frame>
				<location>0.187 0.008 -0.005</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="LMT5">
				<!-- fifth metatarsal head -->
				<socket_parent_frame>/bodyset/calcn_l</socket_parent_frame>
				<location>0.14 0.005 -0.065</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RFHD">
				<!-- front head, above the temple -->
				<socket_parent_frame>/bodyset/head</socket_parent_frame>
				<location>0.07 0.09 0.065</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RBHD">
				<!-- back head -->
				<socket_parent_frame>/bodyset/head</socket_parent_frame>
				<location>-0.09 0.09 0.055</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RSHO">
				<!-- acromio-clavicular joint -->
				<socket_parent_frame>/bodyset/torso</socket_parent_frame>
				<location>-0.01 0.42 0.16</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RUPA">
				<!-- upper arm, lateral -->
				<socket_parent_frame>/bodyset/humerus_r</socket_parent_frame>
				<location>-0.02 -0.15 0.045</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RELB">
				<!-- lateral epicondyle of the humerus -->
				<socket_parent_frame>/bodyset/humerus_r</socket_parent_frame>
				<location>0.015 -0.28 0.04</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RFRM">
				<!-- forearm, lateral -->
				<socket_parent_frame>/bodyset/radius_r</socket_parent_frame>
				<location>0 -0.12 0.04</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RWRA">
				<!-- wrist bar, thumb side (radial styloid) -->
				<socket_parent_frame>/bodyset/radius_r</socket_parent_frame>
				<location>0 -0.225 0.05</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RWRB">
				<!-- wrist bar, pinkie side (ulnar styloid) -->
				<socket_parent_frame>/bodyset/radius_r</socket_parent_frame>
				<location>-0.022 -0.225 -0.022</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RFIN">
				<!-- knuckle of the middle finger -->
				<socket_parent_frame>/bodyset/hand_r</socket_parent_frame>
				<location>-0.01 -0.085 0.005</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RFWT">
				<!-- front waist, near the ASIS -->
				<socket_parent_frame>/bodyset/pelvis</socket_parent_frame>
				<location>0.02 0.03 0.13</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RBWT">
				<!-- back waist, near the PSIS -->
				<socket_parent_frame>/bodyset/pelvis</socket_parent_frame>
				<location>-0.15 0.04 0.065</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RTHI">
				<!-- thigh, lateral, lower third -->
				<socket_parent_frame>/bodyset/femur_r</socket_parent_frame>
				<location>0 -0.26 0.075</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RKNE">
				<!-- lateral femoral epicondyle -->
				<socket_parent_frame>/bodyset/femur_r</socket_parent_frame>
				<location>0.008 -0.404 0.055</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RSHN">
				<!-- shin, lateral, lower half -->
				<socket_parent_frame>/bodyset/tibia_r</socket_parent_frame>
				<location>0.01 -0.24 0.055</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RANK">
				<!-- lateral malleolus -->
				<socket_parent_frame>/bodyset/tibia_r</socket_parent_frame>
				<location>-0.02 -0.385 0.053</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RHEE">
				<!-- heel, posterior calcaneus -->
				<socket_parent_frame>/bodyset/calcn_r</socket_parent_frame>
				<location>-0.03 0.035 0</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RTOE">
				<!-- second metatarsal head -->
				<socket_parent_frame>/bodyset/calcn_r</socket_parent_frame>
				<location>0.187 0.008 0.005</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RMT5">
				<!-- fifth metatarsal head -->
				<socket_parent_frame>/bodyset/calcn_r</socket_parent_frame>
				<location>0.14 0.005 0.065</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="C7">
				<!-- 7th cervical vertebra -->
				<socket_parent_frame>/bodyset/torso</socket_parent_frame>
				<location>-0.085 0.43 0</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="T10">
				<!-- 10th thoracic vertebra -->
				<socket_parent_frame>/bodyset/torso</socket_parent_frame>
				<location>-0.125 0.24 0</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="CLAV">
				<!-- jugular notch -->
				<socket_parent_frame>/bodyset/torso</socket_parent_frame>
				<location>0.03 0.385 0</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="STRN">
				<!-- xiphoid process -->
				<socket_parent_frame>/bodyset/torso</socket_parent_frame>
				<location>0.09 0.22 0</location>
				<fixed>false</fixed>
			</Marker>
			<Marker name="RBAK">
				<!-- right scapula (asymmetric, right side only) -->
				<socket_parent_frame>/bodyset/torso</socket_parent_frame>
				<location>-0.13 0.3 0.08</location>
				<fixed>false</fixed>
			</Marker>
		</objects>
		<groups />
	</MarkerSet>
</OpenSimDocument>
