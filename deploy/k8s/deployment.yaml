# The pargcn server: probes on /healthz (liveness, startup) and /readyz (readiness), models
# from a shared volume (written by the training Job), graceful shutdown within the grace period.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: pargcn
  labels: {app: pargcn}
spec:
  replicas: 2
  selector:
    matchLabels: {app: pargcn}
  template:
    metadata:
      labels: {app: pargcn}
    spec:
      terminationGracePeriodSeconds: 45
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        # The model volume is group-writable by this group (the training Job writes to it).
        fsGroup: 65532
      containers:
        - name: server
          # Push the image to your registry and name it here.
          image: registry.example.com/pargcn:0.1.0
          args: ["serve"]
          ports:
            - {name: http, containerPort: 8080}
          env:
            - {name: PARGCN_ADDR, value: "0.0.0.0:8080"}
            - {name: PARGCN_MODELS, value: /models}
            - {name: PARGCN_DRAIN_SECONDS, value: "30"}
            - {name: PARGCN_RELOAD_INTERVAL, value: "5"}
            # Exposed beyond the cluster: require API keys from the pargcn-api-keys Secret
            # (api-keys-secret.yaml) and uncomment its volume and mount below. The probes
            # stay open.
            # - {name: PARGCN_API_KEYS, value: /etc/pargcn/keys}
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "2", memory: 4Gi}
          startupProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 2
            failureThreshold: 30
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            timeoutSeconds: 3
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
            timeoutSeconds: 3
          volumeMounts:
            - {name: models, mountPath: /models, readOnly: true}
            # - {name: api-keys, mountPath: /etc/pargcn, readOnly: true}
      volumes:
        - name: models
          persistentVolumeClaim: {claimName: pargcn-models}
        # - name: api-keys
        #   secret: {secretName: pargcn-api-keys}
