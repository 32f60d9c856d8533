apiVersion: v1
kind: Service
metadata:
  name: pargcn
  labels: {app: pargcn}
spec:
  selector: {app: pargcn}
  ports:
    - {name: http, port: 80, targetPort: http}
